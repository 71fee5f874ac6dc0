# Longitudinal transport aircraft of "Robust Fault Tolerant Longitudinal Aircraft Control" (Dhadekar & Talole, IFAC PapersOnLine 51-1,
# 2018): flight-path-angle tracking at constant speed with elevator (primary) and stabilizer
# (secondary). The seed's coefficients (Romano & Singh 1990) are not available: this table uses
# the Boeing 747 at flight condition 7 (20,000 ft, Mach 0.8, clean) of Heffley & Jewell (1972),
# as tabulated in Caughey's notes, Table 5.3. The plant (vehicles/longitudinal.py) and the stack
# (ftcstack/papers/stacks/ndi_ude.py) derive the model's a0..a4, be, bs from these values (formulas in
# the module docstrings); the scenario (ftcstack/papers/runners/s001_ndi_ude.py) reads its numbers
# here too.
name: transport_longitudinal
description: >-
  Boeing 747 longitudinal short-period/flight-path model (gamma, theta, q) at 20,000 ft, M 0.8,
  elevator + all-moving stabilizer, +-30 deg, the §001 three-phase fault scenario with the 1-cos
  gust and the 5 sin(2t) input disturbance.
sources:
  heffley: >-
    R. K. Heffley and W. F. Jewell, "Aircraft Handling Qualities Data", NASA CR-2144, December
    1972, Boeing 747 section (flight condition 7: h = 20,000 ft, M = 0.8, W = 636,636 lbf).
  caughey: >-
    D. A. Caughey, "Introduction to Aircraft Stability and Control", course notes for M&AE 5070,
    Cornell University, 2011, Sec. 5.4 "Stability Characteristics of the Boeing 747", Table 5.3
    (longitudinal mass properties and stability derivatives, from Heffley & Jewell; condition 7
    column).
  nelson: >-
    R. C. Nelson, "Flight Stability and Automatic Control", 2nd ed., McGraw-Hill, 1998,
    Appendix B (Boeing 747 geometry: S = 5500 ft^2, c = 27.3 ft); Chapter 4 (Table 4.2) for the
    dimensional derivatives Z_alpha = -(C_L_alpha + C_D0) Q S / m, M_alpha = C_m_alpha Q S c / I_y,
    M_q = C_m_q (c / 2 u0) Q S c / I_y, M_alpha_dot likewise; Sec. 2.5 for the elevator (flap)
    effectiveness parameter tau vs. control-surface area ratio.
  ussa76: >-
    U.S. Standard Atmosphere, 1976 (NOAA/NASA/USAF), at 6096 m geopotential: density
    0.65269 kg/m^3, speed of sound 316.0 m/s.
  paper: >-
    D. D. Dhadekar and S. E. Talole, "Robust Fault Tolerant Longitudinal Aircraft Control",
    IFAC PapersOnLine 51-1 (2018) 604-609 (5th ICACOPDS, Hyderabad), Sec. 5 and eq. (33)-(34);
    REFERENCE.md §001 is its clean restatement.
  stevens: >-
    B. L. Stevens, F. L. Lewis, E. N. Johnson, "Aircraft Control and Simulation", 3rd ed., Wiley,
    2016, the F-16 model's elevator actuator 20.2/(s + 20.2) (time constant 0.0495 s).
  assumed: "assumed by this project (the reason is in each parameter's note)"
params:
  # --- flight condition and mass properties (747, condition 7) ---
  altitude_m: {value: 6096.0, unit: m, source: heffley, note: "20,000 ft"}
  mach: {value: 0.8, unit: "-", source: heffley}
  rho_kgpm3: {value: 0.65269, unit: kg/m^3, source: ussa76}
  sound_speed_mps: {value: 316.0, unit: m/s, source: ussa76}
  g_mps2: {value: 9.80665, unit: m/s^2, source: ussa76, note: "standard gravity"}
  weight_N: {value: 2831891.0, unit: N, source: caughey, note: "636,636 lbf"}
  Iy_kgm2: {value: 44877565.0, unit: kg m^2, source: caughey, note: "33.1e6 slug ft^2"}
  S_m2: {value: 510.97, unit: m^2, source: nelson, note: "5500 ft^2"}
  cbar_m: {value: 8.324, unit: m, source: nelson, note: "27.31 ft"}
  # --- stability derivatives (per rad), condition 7 ---
  CL_alpha: {value: 4.24, unit: 1/rad, source: caughey}
  CD: {value: 0.0174, unit: "-", source: caughey, note: "trim drag coefficient, added to CL_alpha in Z_alpha"}
  Cm_alpha: {value: -0.629, unit: 1/rad, source: caughey}
  Cm_alphadot: {value: -5.40, unit: 1/rad, source: caughey, note: "per (alpha_dot c / 2V)"}
  Cm_q: {value: -20.5, unit: 1/rad, source: caughey, note: "per (q c / 2V)"}
  CL_delta_e: {value: 0.270, unit: 1/rad, source: caughey, note: "enters only b_e via m_alphadot Z_delta (mbar_delta of the paper)"}
  Cm_delta_e: {value: -1.06, unit: 1/rad, source: caughey}
  stab_to_elev_effectiveness: {value: 2.0, unit: "-", source: assumed,
    note: "b_s / b_e. Heffley & Jewell give no stabilizer derivative; an all-moving stabilizer
      deflects the whole tail, the elevator only its rear part, so b_s = b_e / tau_e with the
      elevator effectiveness parameter tau_e ~ 0.5 for an elevator of ~30 % of the tail area
      (Nelson Sec. 2.5)"}
  # --- reference point (paper Sec. 5 initial conditions) ---
  gamma0_deg: {value: 1.5, unit: deg, source: paper, note: "initial flight-path angle"}
  alpha0_deg: {value: 1.5, unit: deg, source: paper, note: "initial angle of attack = model's alpha0"}
  theta0_deg: {value: 3.0, unit: deg, source: paper, note: "initial pitch = model's x20"}
  # --- actuators ---
  delta_max_deg: {value: 30.0, unit: deg, source: paper, note: "+-30 deg, elevator and stabilizer"}
  actuator_tau_s: {value: 0.0495, unit: s, source: stevens,
    note: "assumed for both surfaces: the paper has none; an F-16-class hydraulic servo lag"}
  # --- sensors (assumed, transport-grade IRS / INS and surface position LVDTs) ---
  gamma_noise_deg: {value: 0.02, unit: deg, source: assumed, note: "INS flight-path angle, white, per sample"}
  theta_noise_deg: {value: 0.01, unit: deg, source: assumed, note: "IRS pitch attitude, white, per sample"}
  q_noise_degps: {value: 0.01, unit: deg/s, source: assumed, note: "IRS pitch rate, white, per sample"}
  surface_noise_deg: {value: 0.02, unit: deg, source: assumed, note: "surface position transducer, white"}
  perturb_rel: {value: 0.03, unit: "-", source: assumed,
    note: "exact=False: 1-sigma relative error of the plant's own copy of the aero derivatives (clipped at 2 sigma)"}
  plant_dt_s: {value: 0.001, unit: s, source: assumed, note: "RK4 step of the world (<= the stack's tick)"}
  # --- disturbances (paper Sec. 5, eq. (33)-(34)) ---
  d_in_amp_deg: {value: 5.0, unit: deg, source: paper,
    note: "5 sin(2t), read as degrees of equivalent surface deflection in the input channel:
      x3' += (b_e + b_s) d (REFERENCE eq. for x3'); 5 rad would exceed the +-30 deg limits 10x"}
  d_in_omega_radps: {value: 2.0, unit: rad/s, source: paper}
  gust_Vm_mps: {value: 60.0, unit: m/s, source: paper,
    note: "as printed (eq. 33, 'Vm = 60 m/s'): at V = 252.8 m/s a 13.6 deg angle-of-attack step; the gust stays at Vm after x = dm"}
  gust_dm_m: {value: 120.0, unit: m, source: paper, note: "gust scale; x = distance flown since gust onset (at V)"}
  # --- scenario (paper Sec. 5) ---
  gamma_cmd_deg: {value: 30.0, unit: deg, source: paper}
  t_end_s: {value: 30.0, unit: s, source: paper}
  t_partial_s: {value: 10.0, unit: s, source: paper, note: "elevator at 50 % from here"}
  t_failure_s: {value: 20.0, unit: s, source: paper, note: "elevator failed (w1 = 0) from here"}
  w_partial: {value: 0.5, unit: "-", source: paper}
  gust_case_t_s: {value: [5.0, 15.0, 25.0], unit: s, source: paper, note: "cases 1-3"}
  accept_window_s: {value: 2.0, unit: s, source: assumed, note: "acceptance check: windows excluded after each phase change and gust onset"}
  accept_err_deg: {value: 1.0, unit: deg, source: assumed, note: "acceptance bound on the tracking error"}
  # --- stack (ftcstack/papers/stacks/ndi_ude.py) ---
  tick_hz: {value: 500.0, unit: Hz, source: assumed, note: "stack loop rate (tau_ude / T = 20)"}
  tau_ude_s: {value: 0.04, unit: s, source: assumed,
    note: "paper: 1 ms (needs a several-kHz loop); 40 ms at 500 Hz (the acceptance allows 20-50 ms): the per-sample estimation error (sensor noise through (2/tau) y'') is 2.9 / 2.0 / 1.6 % RMS, 11.6 / 8.3 / 6.5 % peak of the lumped disturbance at 20 / 30 / 40 ms"}
  settling_s: {value: 2.0, unit: s, source: paper, note: "error dynamics, 2 % settling time (the pole pattern is scaled to meet it)"}
  zeta: {value: 0.707, unit: "-", source: paper}
  third_pole_ratio: {value: 5.0, unit: "-", source: assumed,
    note: "third pole of s^3 + k3 s^2 + k2 s + k1 at ratio x zeta wn (non-dominant)"}
  ref_tau_s: {value: 0.8, unit: s, source: assumed,
    note: "gamma_d = 30 deg enters through (1 + ref_tau s)^-3 (paper Assumption 4.4: yd thrice differentiable); the 747's flight path lag 1/|Z_alpha| = 1.6 s makes a step infeasible within +-30 deg"}
  alpha_obs_wn_radps: {value: 8.0, unit: rad/s, source: assumed,
    note: "observer of the air-relative angle-of-attack offset (gust) from the gamma residual, so that gamma_dot, gamma_ddot are 'calculated analytically' (paper Assumption 4.3) with the gust in them"}
  alpha_obs_zeta: {value: 1.0, unit: "-", source: assumed,
    note: "critically damped: with 0.8 the overshoot of alpha_w_hat lengthened the gust saturation (recovery below 1 deg up to 1.87 s after a gust at 5 s, seed 3; 1.23-1.36 s with 1.0, seeds 0-4)"}
  fdd_window_s: {value: 0.25, unit: s, source: assumed, note: "least-squares window of measured vs expected (lagged) surface position"}
  fdd_min_rms_deg: {value: 0.3, unit: deg, source: assumed, note: "excitation needed to update w1 (else hold)"}
  fdd_settle_resid: {value: 0.04, unit: "-", source: assumed,
    note: "settle condition: window residual RMS <= 4 sigma_surface + this x RMS(expected); a window straddling a change fails it and w1 is held"}
  fdd_unity_band: {value: 0.03, unit: "-", source: assumed, note: "|w1 - 1| below this is taken as healthy (stabilizer idle)"}
