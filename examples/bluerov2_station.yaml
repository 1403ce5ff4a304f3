# The BlueROV2 Heavy repositioning slowly from rest. The vehicle starts on the trajectory
# (e1(0) = 0) at rest, and the trajectory starts at rest too (eta_d_dot(0) = eta_d_ddot(0) = 0:
# every component is a (1 - cos)^2 shape), so e2(0) = 0 and ||y(0)|| is made of r(0) (the
# vehicle's net buoyancy) and Q(0) only. `auvsym design examples/bluerov2_station.yaml
# --write-config OUT` searches the gains, the adaptation gains, the weight radii and the region
# (docs/theorem-in-practice.md). With zeta3 on the closed-loop r_dot (the paper's disturbance
# depends on nu) it finds no certified config today: docs/theorem-in-practice.md says why. The
# gains below are a starting point, not certified.
vehicle: bluerov2_heavy

trajectories:
  - name: reposition
    # out to 1 m in surge (reached at t = 16 pi = 50.3 s) and back, a 0.4 m dive, 0.4 rad of yaw
    eta_d: ["0.25*(1 - cos(t/16))**2", "0", "0.1*(1 - cos(t/20))**2", "0", "0",
            "0.1*(1 - cos(t/25))**2"]
    horizon: 100.0                   # [s]

disturbance:
  model: paper                       # the paper's tau_d form (Fischer et al., section VI)
  noise: {kind: smooth, seed: 0, bandwidth: 2.0, components: 8}

controller:
  type: rise_nn
  settings:
    gains: {k1: 2, ks: 50, alpha: 2, beta: 2}
    network:
      hidden: 5
      Gamma1: 10
      Gamma2: 1
      W_B: 1.0
      V_B: 1.0
      W_hat0: {kind: zeros}
      V_hat0: {kind: zeros}

initial_state:
  eta: [0, 0, 0, 0, 0, 0]
  nu: [0, 0, 0, 0, 0, 0]

region:
  R_op: 0.5
  r_dot_max: 5.0
  cos_min: 1.0e-3

simulation:
  horizon: 100.0
  # sampled data at 500 Hz, as in examples/bluerov2_heavy.yaml: the light vehicle and the sign
  # term make continuous CVODES chatter
  mode: sampled
  rate: 500.0
  output_dt: 0.05
  allocation: scaled
