# Written by `auvsym design examples/bluerov2_station.yaml`: the config of examples/bluerov2_station.yaml with the choices
# the design search made (k1 = 0.5, alpha = 4.0759, beta = 12.7074, ks = 2.94283e+07,
# Gamma1 = 10000, Gamma2 = 0.0001, W_B = 0.419797, V_B = 1.01e-12, R_op = 0.380913).
# `auvsym check-gains` on this file: holds, certain.
vehicle: bluerov2_heavy
trajectories:
- name: reposition
  eta_d: [0.25*(1 - cos(t/16))**2, '0', 0.1*(1 - cos(t/20))**2, '0', '0', 0.1*(1 -
      cos(t/25))**2]
  horizon: 100.0
disturbance:
  model: paper
  noise: {kind: smooth, seed: 0, bandwidth: 2.0, components: 8}
gains: {k1: 0.5, ks: 29428259.874483623, alpha: 4.075904083264877, beta: 12.707446210001988}
network:
  hidden: 5
  Gamma1: 10000.0
  Gamma2: 0.0001
  W_B: 0.4197974063572207
  V_B: 1.01e-12
  W_hat0: {kind: zeros}
  V_hat0: {kind: zeros}
initial_state:
  eta: [0, 0, 0, 0, 0, 0]
  nu: [0, 0, 0, 0, 0, 0]
region: {R_op: 0.38091299761885583, r_dot_max: 5.0, cos_min: 0.001}
simulation: {horizon: 100.0, mode: sampled, rate: 500.0, output_dt: 0.05, allocation: scaled}
