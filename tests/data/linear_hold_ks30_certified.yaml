# Test data: the certified file `auvsym design examples/linear_hold.yaml` wrote on 2026-12-15
# (k_s = 30.76; still `holds, certain`), kept because its sampled-loop condition fails below
# 7.06 Hz (the current examples/linear_hold_certified.yaml holds it at every rate).
# Originally written by `auvsym design examples/linear_hold.yaml`: the config of examples/linear_hold.yaml with the choices
# the design search made (k1 = 0.25, alpha = 1.57187, beta = 0.0993978, ks = 30.7631,
# Gamma1 = 0.0316228, Gamma2 = 0.0001, W_B = 1.21145e-05, V_B = 1.01e-12, R_op = 0.0964657).
# `auvsym check-gains` on this file: holds, certain.
vehicle: vehicles/toy_linear.yaml
trajectories:
- name: surge
  eta_d: [0.1*(1 - cos(t/4))**2, '0', '0', '0', '0', '0']
  horizon: 20.0
disturbance: {model: none}
controller:
  type: rise_nn
  settings:
    gains: {k1: 0.25, ks: 30.763123399124897, alpha: 1.5718713510869504, beta: 0.09939778584697846}
    network:
      hidden: 2
      Gamma1: 0.03162277660168379
      Gamma2: 0.0001
      W_B: 1.2114532132846269e-05
      V_B: 1.01e-12
      W_hat0: {kind: zeros}
      V_hat0: {kind: zeros}

initial_state:
  eta: [0.02, 0.01, 0, 0, 0, 0.02]
  nu: [0, 0, 0, 0, 0, 0]
region: {R_op: 0.09646573379520906, r_dot_max: 1.0}
estimation: {samples: 2000, seed: 0, multistart: 4}
simulation: {horizon: 20.0, mode: continuous, output_dt: 0.01, rtol: 1.0e-05, atol: 1.0e-07}
