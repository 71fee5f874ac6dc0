name: rlv_attitude
description: >
  Reusable-launch-vehicle rigid-body attitude (Zhu et al. 2002, the illustrative
  example: Euler-angle kinematics, dh/dt = -omega x h + tau, h = J omega) with X-33 mass
  properties and redundant effectors: left/right elevons, left/right rudders (deflection and rate
  limits, first-order actuator lag) and three reaction-control (RCS) jet couples (roll, pitch,
  yaw). tau = B u; effector order u = [elevon_L, elevon_R, rudder_L, rudder_R, rcs_roll,
  rcs_pitch, rcs_yaw] in [rad, rad, rad, rad, 1, 1, 1] (RCS as a thrust fraction of full
  couple, pulse-width averaged). Plus the DFTC stack's gains and the reproduction scenario.
sources:
  zhu2002: >
    J. J. Zhu, D. A. Lawrence, J. Fisher, Y. B. Shtessel, A. S. Hodel, P. Lu, "Direct Fault
    Tolerant RLV Attitude Control - A Singular Perturbation Approach", extended abstract,
    AIAA Guidance, Navigation and Control Conference 2002: sections 2-5, the illustrative example (rigid body, inner loop
    tau_c = K_inner J (omega_c - omega), outer loop omega_c = K_outer R^-1 (gamma_c - gamma)),
    a(t), a_eff with kappa(a) = a^r, K_eff = 1/a_eff, T_min as the abort indicator.
  shtessel2000: >
    Y. Shtessel, C. Hall, M. Jackson, "Reusable Launch Vehicle Control in Multiple-Time-Scale
    Sliding Modes", Journal of Guidance, Control, and Dynamics 23(6):1013-1020, 2000
    (NASA NTRS 20000067661): X-33 inertia matrix used in its simulation,
    J = [[434270, 0, 17880], [0, 961200, 0], [17880, 0, 1131541]] slug ft^2; converted here
    with 1 slug ft^2 = 1.35582 kg m^2. (Values quoted from that paper as recalled; the full
    text was not re-read in this session, see docs/REPRODUCTION.md §000.)
  hall1998: >
    C. E. Hall, M. W. Gallaher, N. D. Hendrix, "X-33 Attitude Control System Design for
    Ascent, Transition, and Entry Flight Regimes", AIAA-98-4411, 1998 (NASA NTRS 19980237256):
    the X-33 mixes aerosurfaces (elevons, rudders, body flaps), RCS thrusters and aerospike
    thrust-vector control; used here for the choice of effector set only, not for numbers.
  assumed: >
    assumed by the ftcstack reproduction of Zhu et al. 2002; each note says why. The extended
    abstract gives no numbers for its example, so effector derivatives, limits, noise, gains
    and the scenario are chosen to make the example concrete and are stated here.
params:
  # ------------------------------------------------------------------ plant: mass properties
  J_xx_kg_m2: {value: 588791.0, unit: kg m^2, source: shtessel2000, note: "434270 slug ft^2"}
  J_yy_kg_m2: {value: 1303212.0, unit: kg m^2, source: shtessel2000, note: "961200 slug ft^2"}
  J_zz_kg_m2: {value: 1534157.0, unit: kg m^2, source: shtessel2000, note: "1131541 slug ft^2"}
  J_xz_kg_m2: {value: 24242.0, unit: kg m^2, source: shtessel2000, note: "17880 slug ft^2 (product of inertia, J = [[Jxx,0,Jxz],[0,Jyy,0],[Jxz,0,Jzz]])"}
  # ------------------------------------------------------------------ plant: effectors
  B_nm_per_unit:
    value:
      - [400000.0, -400000.0, 60000.0, 60000.0, 120000.0, 0.0, 0.0]
      - [800000.0, 800000.0, 0.0, 0.0, 0.0, 265000.0, 0.0]
      - [0.0, 0.0, 450000.0, 450000.0, 0.0, 0.0, 200000.0]
    unit: N m per rad (surfaces) / N m per unit (RCS)
    source: assumed
    note: >
      control effectiveness tau = B u at one entry flight condition (rows L, M, N; columns
      elevon_L, elevon_R, rudder_L, rudder_R, rcs_roll, rcs_pitch, rcs_yaw). Sized so the
      healthy set gives ~0.8 rad/s^2 in pitch, ~1.0 in roll, ~0.4 in yaw with the X-33 inertia
      (aerosurfaces dominant, RCS ~20-30 %; the pitch RCS couple 265 kN m makes the jammed left elevon leave 40 % of the set along the manoeuvre direction), as for an RLV in entry; elevons act in pitch
      (symmetric) and roll (differential), rudders in yaw with a small roll coupling.
  u_min:
    value: [-0.5236, -0.5236, -0.5236, -0.5236, -1.0, -1.0, -1.0]
    unit: rad / 1
    source: assumed
    note: "aerosurface deflection limits +-30 deg (same as the §001 transport's +-30 deg); RCS couple fraction -1..1"
  u_max:
    value: [0.5236, 0.5236, 0.5236, 0.5236, 1.0, 1.0, 1.0]
    unit: rad / 1
    source: assumed
    note: "+-30 deg; RCS +-1"
  rate_max_per_s:
    value: [1.0472, 1.0472, 1.0472, 1.0472, 50.0, 50.0, 50.0]
    unit: rad/s / 1/s
    source: assumed
    note: "aerosurface rate limit 60 deg/s (electromechanical actuator class); RCS valves effectively unlimited"
  tau_act_s:
    value: [0.05, 0.05, 0.05, 0.05, 0.02, 0.02, 0.02]
    unit: s
    source: assumed
    note: "first-order actuator lag: surfaces 20 rad/s bandwidth, RCS 50 rad/s (pulse averaging)"
  # ------------------------------------------------------------------ plant: sensors, integration, perturbation
  sigma_att_rad: {value: 0.0005, unit: rad, source: assumed, note: "attitude (navigation) noise 0.03 deg per sample, white"}
  sigma_rate_rad_s: {value: 0.001, unit: rad/s, source: assumed, note: "rate-gyro noise per sample, white"}
  sigma_u:
    value: [0.0017, 0.0017, 0.0017, 0.0017, 0.01, 0.01, 0.01]
    unit: rad / 1
    source: assumed
    note: "effector position feedback noise: 0.1 deg on surfaces, 1 % on RCS chamber-pressure readback"
  dt_int_s: {value: 0.0025, unit: s, source: assumed, note: "fixed-step RK4 sub-step (400 Hz, 8x the 50 Hz flight-control rate)"}
  pert_inertia_frac: {value: 0.05, unit: "1", source: assumed, note: "exact=False: each inertia element x (1 + U(-f, f)), seeded (mass-property dispersion)"}
  pert_effect_frac: {value: 0.10, unit: "1", source: assumed, note: "exact=False: each B column x (1 + U(-f, f)), seeded (aero-data dispersion)"}
  # ------------------------------------------------------------------ stack
  tick_hz: {value: 50.0, unit: Hz, source: assumed, note: "flight-control rate, 50 Hz as in RLV ascent/entry autopilots"}
  K_inner_rad_s: {value: 5.0, unit: 1/s, source: zhu2002, note: "inner-loop gain of tau_c = K_inner J (omega_c - omega); value assumed (the abstract gives none)"}
  K_outer_rad_s: {value: 1.0, unit: 1/s, source: zhu2002, note: "outer-loop gain of omega_c = K_outer R^-1 e; eps = K_outer/K_inner = 0.2 (small, as the example requires); value assumed"}
  K_I_outer_rad_s2: {value: 1.0, unit: 1/s^2, source: assumed, note: "outer-loop integral gain (PI, as the paper's text: 'PI controller ... integrator windup'); rejects the constant torque of a stuck surface. Scaled by K_eff^2 (bandwidth scaling) under DFTC"}
  dftc_window_s: {value: 1.0, unit: s, source: zhu2002, note: "moving window T of a_eff; value assumed"}
  dftc_r: {value: 2.0, unit: "1", source: zhu2002, note: "kappa(a) = a^r, r > 1; value assumed"}
  dftc_k_min: {value: 0.1, unit: "1", source: assumed, note: "floor of K_eff (outer bandwidth never below 10 %)"}
  dftc_alloc_eps: {value: 1.0e-6, unit: "1", source: assumed, note: "allocation QP regulariser on |u|^2 relative to |B|^2 (minimum-effort tie-break)"}
  dftc_pref_weight: {value: 100.0, unit: "1", source: assumed, note: "preferred-axis policy: weight of the preferred axis' torque error in the allocation QP"}
  mon_tol: {value: [0.035, 0.035, 0.035, 0.035, 0.15, 0.15, 0.15], unit: rad / 1, source: assumed, note: "effector monitor: |measured - predicted| above this (2 deg / 15 %) counts as not following"}
  mon_persist_s: {value: 0.2, unit: s, source: assumed, note: "effector monitor: time not following before the allocation takes it as stuck at its measured position"}
  tmin_abort_s: {value: 3.0, unit: s, source: zhu2002, note: "autocommander: T_min over this = the manoeuvre cannot be completed in the guidance's time budget; value assumed"}
  tmin_debounce_s: {value: 0.5, unit: s, source: assumed, note: "T_min must stay over the threshold this long before the abort"}
  tmin_e_tol_rad: {value: 0.01, unit: rad, source: assumed, note: "error counted as 'at the target' in T_min (0.6 deg)"}
  # ------------------------------------------------------------------ scenario s000_dftc_rlv
  scn_duration_s: {value: 40.0, unit: s, source: assumed, note: "run length"}
  scn_fault_t_s: {value: 2.0, unit: s, source: assumed, note: "effector failure time (before the manoeuvre)"}
  scn_fail_idx: {value: 0, unit: "1", source: assumed, note: "the failure: left elevon (effector 0) jammed at neutral; leaves ~40 % of the attainable moment along the manoeuvre's direction J e (measured per seed on the true plant: s*_failed(d) / s*_healthy(d))"}
  scn_fail_pos_rad: {value: 0.0, unit: rad, source: assumed, note: "jam position of the failed elevon (neutral)"}
  scn_step_t_s: {value: 5.0, unit: s, source: assumed, note: "manoeuvre start"}
  scn_step_rad: {value: [0.3491, 0.6981, 0.0], unit: rad, source: assumed, note: "manoeuvre M: attitude change [phi, theta, psi] = [20, 40, 0] deg"}
  scn_step_dur_s: {value: 2.5, unit: s, source: assumed, note: "M is flown as a guidance profile gamma_c = step (1 - cos(pi t / T)) / 2 over T (with its rate as feed-forward); peak demand ~0.55 rad/s^2 in pitch: inside the healthy set (~0.85), outside the failed one (~0.3 in pitch along J e)"}
  scn_big_step_rad: {value: [0.5236, 1.0472, 0.0], unit: rad, source: assumed, note: "abort case: an instantaneous guidance step [30, 60, 0] deg; rest-to-rest T_min ~2.4 s on the healthy set (< 3 s), ~3.8 s on the failed one (> 3 s)"}
  scn_settle_tol_rad: {value: 0.0175, unit: rad, source: assumed, note: "settled = attitude error below 1 deg on every axis"}
