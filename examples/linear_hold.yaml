# A decoupled linear test vehicle (M = 2 I, D = 3 I; examples/vehicles/toy_linear.yaml, not a
# physical vehicle) moving 0.4 m in surge from rest, starting 2 cm (and 0.02 rad in yaw) off
# the trajectory, without disturbance. Small enough for Theorem 2 to certify a usable config:
# `auvsym design examples/linear_hold.yaml --write-config examples/linear_hold_certified.yaml`
# finds one with k_s of the order of 1e3, and `auvsym roa` on that file compares the certified
# region of attraction with the one measured by Monte Carlo (docs/theorem-in-practice.md).
vehicle: vehicles/toy_linear.yaml

trajectories:
  - name: surge
    eta_d: ["0.1*(1 - cos(t/4))**2", "0", "0", "0", "0", "0"]
    horizon: 20.0

disturbance: {model: none}

controller:
  type: rise_nn
  settings:
    gains: {k1: 1.0, ks: 50.0, alpha: 2.0, beta: 1.0}
    network:
      hidden: 2
      Gamma1: 1.0
      Gamma2: 1.0
      W_B: 0.01
      V_B: 0.01
      W_hat0: {kind: zeros}
      V_hat0: {kind: zeros}

initial_state:
  eta: [0.02, 0.01, 0, 0, 0, 0.02]
  nu: [0, 0, 0, 0, 0, 0]

region: {R_op: 0.3, r_dot_max: 1.0}

estimation: {samples: 2000, seed: 0, multistart: 4}

# rtol 1e-5, atol 1e-7: the sign term makes e2 chatter once it reaches 0, and at the default
# 1e-6 / 1e-8 CVODES takes four times the steps for the same final errors (to 1e-6 m)
simulation: {horizon: 20.0, mode: continuous, output_dt: 0.01, rtol: 1.0e-5, atol: 1.0e-7}
