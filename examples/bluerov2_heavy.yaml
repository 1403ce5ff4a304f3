# A survey pattern a BlueROV2 Heavy would fly, tracked by the RISE + NN controller through the
# vehicle's eight T200 thrusters (allocation and saturation in the plant).
# Vehicle: auvsym/model/vehicles/data/bluerov2_heavy.yaml (von Benzon et al. 2022, Table A1;
# provenance in docs/vehicles/bluerov2_heavy.md). Numbers quoted below come from
# `auvsym simulate examples/bluerov2_heavy.yaml --out run-rov/` (docs/vehicles.md).

vehicle: bluerov2_heavy

trajectories:
  - name: survey
    # a circle of radius 1.5 m at 0.25 m/s, a slow 1 m dive, a full turn in yaw every 75 s,
    # and small roll and pitch motions (about 3 deg) that use the full actuation
    eta_d: ["1.5*sin(t/6)", "1.5*(1 - cos(t/6))", "0.5*(1 - cos(t/20))",
            "0.05*sin(t/4)", "0.05*sin(t/5)", "-t/12"]
    horizon: 100.0                   # [s]

disturbance:
  model: paper                       # the paper's tau_d form (Fischer et al., section VI)
  noise: {kind: smooth, seed: 0, bandwidth: 2.0, components: 8}

controller:
  type: rise_nn
  settings:
    gains:
      # scaled to the vehicle: M is about [20, 21, 32, 0.45, 0.37, 0.59] (kg, kg m^2); chosen by the
      # runs recorded in docs/vehicles.md (final |e1| below 1e-3 with no thruster saturated)
      k1: [2, 2, 2, 2, 2, 2]
      ks: [500, 500, 500, 50, 50, 50]
      alpha: [2, 2, 2, 2, 2, 2]
      beta: [2, 2, 2, 0.2, 0.2, 0.2]
    network:
      hidden: 5
      Gamma1: 10
      Gamma2: 1
      W_B: 1.0e4                         # squared Frobenius radii, never reached on this run
      V_B: 1.0e3
      W_hat0: {kind: zeros}
      V_hat0: {kind: uniform, low: 0.0, high: 1.0, seed: 0}

initial_state:
  eta: [0, 0, 0, 0, 0, 0]
  nu: [0, 0, 0, 0, 0, 0]

region:
  R_op: 1.4
  r_dot_max: 50.0
  cos_min: 1.0e-3

simulation:
  horizon: 100.0
  # sampled data at 500 Hz: the light vehicle and the sign term make continuous CVODES chatter
  # (about 5e6 steps, 40 s of wall time, measured); the sampled loop is what the vehicle runs
  mode: sampled
  rate: 500.0
  integrator: cvodes
  rtol: 1.0e-6
  atol: 1.0e-8
  output_dt: 0.05
  allocation: scaled                 # pseudo-inverse, scaled into the thrust limits
