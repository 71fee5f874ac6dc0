name: uuv_npsteering
description: >-
  NPS UUV (AUV II) decoupled steering subsystem, states [v sway m/s, r yaw rate rad/s, psi heading rad],
  inputs [bow rudder, stern rudder] rad, outputs [r, psi]; the plant, sensors and faults of Nabil, Sobaih & Abou Zalam, "Active Fault Tolerant Control of Unmanned Underwater Vehicles", 2013
  (Nabil et al. 2013) with the KF-bank FDD and eigenstructure-reconfiguration settings of the stack
  (ftcstack/papers/stacks/uuv_ftc.py) and the paper's scenario (ftcstack/papers/runners/s004_uuv.py).
sources:
  nabil2013: >-
    E. Nabil, A. A. Sobaih, B. Abou-Zalam, "Active Fault tolerant Control of Unmanned Underwater Vehicles",
    International Journal of Automation and Power Engineering (IJAPE) 2(3):41-50, March 2013
  reference: >-
    ftcstack shared REFERENCE.md §004: the continuous matrices reconstructed from the garbled seed text of
    nabil2013 eq. (26)-(27); their zero-order hold at 0.1 s gives the discrete A, B printed after eq. (29)
    (tests/test_paper_004.py checks it)
  healey1993: >-
    A. J. Healey, D. Lienard, "Multivariable Sliding Mode Control for Autonomous Diving and Steering of
    Unmanned Underwater Vehicles", IEEE Journal of Oceanic Engineering 18(3):327-339, 1993 (NPS AUV II model)
  mss_npsauv: >-
    T. I. Fossen et al., Marine Systems Simulator (MSS), VESSELS/npsauv.m (github.com/cybergalactic/MSS;
    T. Lauvdal 1994, after healey1993): "max_ui(1..5) = 20*pi/180; % max value delta_r ... (rad)"
  chi2: >-
    chi-square quantile of the normalised innovation squared of a consistent Kalman filter: Y. Bar-Shalom,
    X. R. Li, T. Kirubarajan, Estimation with Applications to Tracking and Navigation, Wiley 2001, Sec. 5.4
  assumed: assumed, no published value; the reason is in the note
params:
  # ------------------------------------------------------------------ plant
  ts_s: {value: 0.1, unit: s, source: nabil2013, note: "sampling period of the ZOH model, text before the printed A, B"}
  a_c:
    value: [[-0.6383, -1.4439, 0.0], [0.0591, -0.4659, 0.0], [0.0, 1.0, 0.0]]
    unit: "SI, x = [v m/s, r rad/s, psi rad]"
    source: reference
    note: "nabil2013 eq. (26) continuous system matrix"
  b_c:
    value: [[0.1708, -0.2650], [0.1924, 0.302], [0.0, 0.0]]
    unit: "SI per rad of rudder"
    source: reference
    note: "nabil2013 eq. (26) input matrix, columns bow rudder, stern rudder"
  c:
    value: [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    unit: "-"
    source: nabil2013
    note: "eq. (27): y = [r, psi]"
  a_d_printed:
    value: [[0.9378, -0.1366, 0.0], [0.005592, 0.9541, 0.0], [0.0002848, 0.09769, 1.0]]
    unit: "-"
    source: nabil2013
    note: "printed discrete A after eq. (29); only used to check the ZOH"
  b_d_printed:
    value: [[0.01521, -0.02777], [0.01884, 0.02943], [0.0009488, 0.001484]]
    unit: "SI per rad"
    source: nabil2013
    note: "printed discrete B after eq. (29); only used to check the ZOH"
  k_paper_printed:
    value: [[-0.1866, -0.0953, 0.0240], [-0.2971, 0.1285, 0.1473]]
    unit: "rad per SI state"
    source: nabil2013
    note: "gain K printed in 'Simulation Results' (rows bow, stern; read from the garbled seed); only used to show it does not place eig_desired (eig(A + B K) = 0.916, 0.971, 1.012, as the paper says)"
  rudder_limit_rad: {value: [0.3490659, 0.3490659], unit: rad, source: mss_npsauv, note: "+-20 deg on every control surface of NPS AUV II"}
  rudder_rate_limit_rad_s:
    value: [0.7, 0.7]
    unit: rad/s
    source: assumed
    note: "40 deg/s fin servo slew; nabil2013 has no actuator dynamics; in the §004 scenario it binds for one sample, at the reconfiguration (the run reports the peak rudder rate)"
  substep_s: {value: 0.01, unit: s, source: assumed, note: "RK4 step of the plant; the ZOH error vs expm is ~1e-10"}
  perturbation_rel:
    value: 0.01
    unit: "-"
    source: assumed
    note: "exact=False: every nonzero entry of a_c, b_c off by a seeded uniform +-1 % (identification uncertainty of the hydrodynamic derivatives); the stack keeps the nominal table"
  sigma_r_meas_rad_s:
    value: 0.0001
    unit: rad/s
    source: assumed
    note: "yaw-rate gyro white noise at 10 Hz (0.0057 deg/s, fibre-optic-gyro class); nabil2013 states 'random noise' without a value"
  sigma_psi_meas_rad:
    value: 0.0002
    unit: rad
    source: assumed
    note: "heading white noise at 10 Hz (0.011 deg, FOG attitude-heading reference class); not stated in nabil2013"
  sigma_w:
    value: [0.0001, 0.00003, 0.0]
    unit: "[m/s, rad/s, rad] per sample"
    source: assumed
    note: "w_k of eq. (28), sea disturbance on sway and yaw rate per 0.1 s sample; none on the kinematic psi row; value not given in nabil2013"
  # ------------------------------------------------------------------ scenario (nabil2013 'Simulation Results')
  x0: {value: [0.0, 0.0, 0.0], unit: "[m/s, rad/s, rad]", source: nabil2013, note: "x(0) = [0 0 0]^T"}
  fault_actuator: {value: 2, unit: "1-based index", source: nabil2013, note: "second actuator = stern rudder"}
  fault_gamma: {value: 0.75, unit: "-", source: nabil2013, note: "loss of effectiveness gamma_a2 (B_f = B (I - Gamma_a))"}
  fault_sample: {value: 50, unit: sample, source: nabil2013, note: "introduced at the sampling instant 50"}
  eig_desired: {value: [0.9158, 0.9094, 1.0], unit: "-", source: nabil2013, note: "desired discrete closed-loop eigenvalues; 1 = the heading integrator left in place"}
  psi_ref_deg: {value: 20.0, unit: deg, source: nabil2013, note: "constant heading of 20 deg reached through a yaw-rate reference profile (Fig. 4)"}
  r_ref_max_deg_s:
    value: 1.0
    unit: deg/s
    source: assumed
    note: "plateau of the trapezoidal yaw-rate reference; nabil2013 Fig. 4's values are not legible in the seed"
  r_ref_ramp_s: {value: 2.0, unit: s, source: assumed, note: "ramp time of the trapezoidal yaw-rate reference (Fig. 4 shape)"}
  n_samples: {value: 400, unit: sample, source: assumed, note: "40 s run: the 20 deg turn ends at ~22 s, then 18 s of hold"}
  # ------------------------------------------------------------------ stack: KF bank FDD
  fdd_q_model:
    value: [0.00015, 0.00005, 0.000005]
    unit: "[m/s, rad/s, rad] per sample"
    source: assumed
    note: "process-noise std of the bank's filters: sigma_w plus the +-1 % model error at the scenario's states (tuned on 10 seeds: fault-free residual peak 8.9 against the 9.37 threshold)"
  fdd_gamma_p0: {value: 0.2, unit: "-", source: assumed, note: "initial and reopened variance of a free effectiveness state (an excluded component)"}
  fdd_gamma_q: {value: 0.002, unit: "-", source: assumed, note: "random-walk variance per sample of a free effectiveness state (a trade: larger lets act1 follow the stern loss, smaller keeps act2 sensitive)"}
  est_gamma_p0: {value: 0.0001, unit: "-", source: assumed, note: "initial variance of the estimators' effectiveness (healthy at start, 0.01 sigma); reopened to fdd_gamma_p0 at detection"}
  est_gamma_q: {value: 0.000001, unit: "-", source: assumed, note: "random-walk variance per sample of the effectiveness in the estimators (slow: a settling, accurate estimate; reopened to fdd_gamma_p0 at detection)"}
  fdd_sigma_u_excluded_rad: {value: 0.1, unit: rad, source: assumed, note: "the sensor filters exclude both rudders: unknown inputs, process noise sigma^2 B B^T (a typical steering deflection, 5.7 deg)"}
  fdd_gamma_var_floor: {value: 0.0004, unit: "-", source: assumed, note: "variance floor (0.02^2) of a free effectiveness in the projection cost d^2 / P (the filter is never more sure than the model error allows)"}
  fdd_reopen_prob: {value: 0.999, unit: "-", source: chi2, note: "a single nominal-filter NIS over this chi2(2) quantile reopens every free effectiveness variance to fdd_gamma_p0"}
  fdd_window: {value: 5, unit: sample, source: assumed, note: "moving window of the averaged NIS; 3 put the slowest seed at 7 samples after the fault, 5 at <= 5"}
  fdd_p_false_alarm: {value: 0.000001, unit: "-", source: chi2, note: "threshold = chi2 quantile (1 - p, 2 window dof) / window"}
  fdd_min_excitation_rad: {value: 0.002, unit: rad, source: assumed, note: "the random-walk variance of a free rudder effectiveness is only added while its command exceeds this (unobservable near 0)"}
  fdd_excitation_sigmas: {value: 10.0, unit: "sigma", source: assumed, note: "the random-walk variance of a free sensor scale is only added while |C_s x| exceeds this many noise sigmas"}
  # ------------------------------------------------------------------ stack: reconfiguration (eq. (70)-(87))
  reconf_delta: {value: 0.01, unit: "-", source: assumed, note: "delta_i of eq. (70): |gamma_k - gamma_k-1| < delta"}
  reconf_settle_samples: {value: 3, unit: sample, source: assumed, note: "eq. (70) must hold this many consecutive samples"}
  reconf_redesign_delta: {value: 0.01, unit: "-", source: assumed, note: "a later redesign when the settled estimate moved by more than this from the one in use"}
  min_effectiveness: {value: 0.05, unit: "-", source: assumed, note: "below this a rudder is treated as lost in the redesign (K_fwd by least squares)"}
