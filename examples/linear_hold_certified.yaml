# Written by `auvsym design examples/linear_hold.yaml`: the config of examples/linear_hold.yaml with the choices
# the design search made (k1 = 0.5, alpha = 1.22428, beta = 0.104454, ks = 8.17968,
# Gamma1 = 0.01, Gamma2 = 0.0001, W_B = 1.21145e-05, V_B = 1.01e-12, R_op = 0.121605).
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
    gains: {k1: 0.5, ks: 8.17968197463904, alpha: 1.2242813772758052, beta: 0.10445384511528034}
    network:
      hidden: 2
      Gamma1: 0.01
      Gamma2: 0.0001
      W_B: 1.2114532132846269e-05
      V_B: 1.01e-12
      W_hat0: {kind: zeros}
      V_hat0: {kind: zeros}

initial_state:
  eta: [0.02, 0.01, 0, 0, 0, 0.02]
  nu: [0, 0, 0, 0, 0, 0]
region: {R_op: 0.12160517782828623, r_dot_max: 1.0}
estimation: {samples: 2000, seed: 0, multistart: 4}
simulation: {horizon: 20.0, mode: continuous, output_dt: 0.01, rtol: 1.0e-05, atol: 1.0e-07}
