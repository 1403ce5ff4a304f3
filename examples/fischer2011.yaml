# The simulation of section VI of Fischer, Bhasin & Dixon, "Nonlinear Control of an Autonomous
# Underwater Vehicle: A RISE-Based Approach", as read in docs/formulation.md section 8.
# Every value the paper does not print is marked GUESS with the reason.

# Healey & Lienard 1993 coefficient set (the Swimmer Delivery Vehicle set, see the vehicle file),
# fully actuated by tau.
vehicle: nps_auv

trajectories:
  - name: helix                      # (46)
    eta_d: ["2*sin(t/10)", "2*cos(t/10)", "t/20", "0", "0", "-t/10"]
    horizon: 100.0                   # GUESS: the paper prints no horizon; 100 s is our choice [s]

disturbance:
  # tau_d = [u sin(t/2), 0.5 v sin(t/4), 0.2 w n(t), 0, 0, 0]
  model: paper
  noise:
    # DEPARTURE: the paper's rand() per step has no bounded derivative (Assumption 2 fails);
    # the default is smooth, seeded, band-limited noise in [-1, 1] with known derivative bounds.
    # `kind: sample_and_hold` keeps the paper's literal form.
    kind: smooth
    seed: 0                          # GUESS: any seed
    bandwidth: 2.0                   # GUESS: highest frequency [rad/s]
    components: 8                    # GUESS: number of sinusoids

controller:
  type: rise_nn
  settings:
    gains:                               # printed as diagonal matrices from these vectors
      k1: [1, 1, 0.5, 3, 3, 5]
      ks: [4000, 4000, 7000, 8000, 8000, 7000]
      alpha: [0.2, 0.2, 0.1, 0.1, 0.1, 0.2]
      beta: [0.3, 0.3, 0.3, 0.3, 0.3, 0.1]
    network:
      hidden: 5                          # N2
      Gamma1: 2000                       # 2000 I_6 (N2 + 1 = 6)
      Gamma2: 500                        # DEPARTURE: printed as 500 I_6, a misprint: Gamma2 is 19 x 19
      # GUESS: the paper gives no W_B, V_B. Without projection the estimates reach about
      # ||W_hat||_F ~ 3e2 and ||V_hat||_F ~ 1.3e2 over 100 s (docs/formulation.md section 8); these radii
      # (1e3 and about 316) are never reached, so projection stays inactive as in the paper.
      W_B: 1.0e6                         # squared Frobenius radius of W
      V_B: 1.0e5                         # squared Frobenius radius of V
      W_hat0: {kind: zeros}              # W_hat(0) = zeros(N2 + 1, 6)
      V_hat0: {kind: uniform, low: 0.0, high: 1.0, seed: 0}   # rand(19, N2); GUESS: seed 0

initial_state:
  eta: [0, 2, 0, 0, 0, 0]            # printed with five entries; psi(0) = 0
  nu: [0, 0, 0, 0, 0, 0]

region:
  # GUESS: the operating region is not in the paper. `auvsym info examples/fischer2011.yaml`
  # gives ||z(0)|| = 0.6179 (e1(0) = 0, e2(0) = nu_d(0) = [0.2, 0, 0.05, 0, 0, -0.1], and
  # r(0) = e2_dot(0) + alpha e2(0) = [0.24, -0.02, 0.03, 0, 0, -0.52] through the plant's
  # nu_dot(0)); R_op = 1 leaves room around it.
  R_op: 1.0
  r_dot_max: 10.0                    # GUESS: assumed bound on ||r_dot||, checked by simulate
  cos_min: 1.0e-3

estimation:
  samples: 20000
  seed: 0
  multistart: 8

simulation:
  horizon: 100.0
  mode: continuous
  integrator: cvodes
  # method: adams or bdf; unset = adams (functional iteration), retried with bdf if it fails
  rtol: 1.0e-6
  atol: 1.0e-8
  rate: 1000.0                       # sampled mode [Hz]
  output_dt: 0.05
  e1_threshold: 1.0e-3               # theorem check e1 -> 0 over the final window (docs/simulate.md)
  final_window: 0.1                  # the last 10 % of the horizon
