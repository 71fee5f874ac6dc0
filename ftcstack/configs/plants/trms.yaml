name: trms
description: >-
  Twin-rotor MIMO system (Feedback Instruments TRMS 33-220), the nonlinear 2-DOF model of the
  manufacturer's manual: elevation psi (vertical plane, main rotor) and azimuth phi (horizontal
  plane, tail rotor), first-order rotor "momentum" dynamics tau_i = k_i / (T_i1 s + T_i0) u_i,
  quadratic thrust maps M_i = a_i tau_i^2 + b_i tau_i, gravity, viscous + Coulomb friction, the
  gyroscopic moment K_gy M_1 phi' cos(psi) on elevation and the main rotor's reaction torque
  M_R = K_c (T_0 s + 1)/(T_p s + 1) tau_1 on azimuth; inputs +-2.5 V. Used by vehicles/trms.py
  (the world) and ftcstack/papers/stacks/trms_smc.py (the nominal model of the stack), scenario
  s002_trms_asmc (the adaptive robust FTC thesis' ARFTC: adaptive second-order sliding mode FTC).
sources:
  feedback_manual: >-
    Feedback Instruments Ltd., "Twin Rotor MIMO System Control Experiments 33-949S" (manual of
    the TRMS 33-220), Crowborough, UK, section "TRMS modelling": the nonlinear model
    (elevation: I1 psi'' = M1 - M_FG - M_Bpsi - M_G, M1 = a1 tau1^2 + b1 tau1, M_FG = Mg sin psi,
    M_Bpsi = B1psi psi' + B2psi sign(psi'), M_G = Kgy M1 phi' cos psi; azimuth: I2 phi'' = M2 -
    M_Bphi - M_R, M2 = a2 tau2^2 + b2 tau2, M_Bphi = B1phi phi' + B2phi sign(phi'), M_R = Kc
    (T0 s + 1)/(Tp s + 1) tau1; rotors tau1 = k1/(T11 s + T10) u1, tau2 = k2/(T21 s + T20) u2)
    and its parameter table. The equation numbers (M1)-(M10) are ours (vehicles/trms.py); the
    table's values are checked against the jamris2025 restatement, the manual's text was not
    available to us.
  jamris2025: >-
    "Feedback Linearization Controller with Thau Observer Applied to an Autonom[...]" (title
    truncated in the copy we read), Journal of Automation, Mobile Robotics and Intelligent
    Systems (JAMRIS), open access, Sep 2025, reference-global.com/article/10.14313/jamris-2025-026,
    doi:10.14313/jamris-2025-026, table "The TRMS parameters - from the 'feedback'
    manufacturer" (the same values restated; it prints Kgy as 0.5 s/rad, see the note on Kgy).
  scirep2022: >-
    "Real-time robust generalized dynamic inversion based optimization control for coupled twin
    rotor MIMO system", Scientific Reports 12 (2022), doi:10.1038/s41598-022-21357-3, Table 2
    "The parameters of TRMS" (the manual's values restated, k_gy = 0.05; it prints b2 as 0.9
    and k_c as 2 where JAMRIS 2025 has 0.09 and -0.2).
  failure_scenario: >-
    The ftcstack failure scenario for the thesis' ARFTC on the TRMS (the acceptance): main rotor loses 60 %
    (K = 0.4) plus the tail rotor locked at its trim value for 5 s.
  thesis002: >-
    The adaptive robust fault-tolerant control thesis (ARFTC, AMMFTC, FTAC): its ARFTC (second-order sliding mode on sliding
    variables, Gao's reaching law, adaptive compensation of unknown loss-of-effectiveness and
    lock-in-place failures, u_j = K_j v_j or u_j = u_Fj) and its metrics (max overshoot,
    convergence time, steady-state error of e = y - yr, CE = integral u^2 dt, TV = sum |u_k+1 -
    u_k|).
  assumed: >-
    Chosen for this reproduction where the manual and the thesis give no number; the note of
    each value says why.
params:
  # ---------------------------------------------------------------- plant (manual's table)
  I1_kgm2: {value: 0.068, unit: kg m^2, source: feedback_manual, note: "moment of inertia of the vertical (elevation) rotation"}
  I2_kgm2: {value: 0.02, unit: kg m^2, source: feedback_manual, note: "moment of inertia of the horizontal (azimuth) rotation"}
  a1: {value: 0.0135, unit: N m, source: feedback_manual, note: "main rotor thrust map M1 = a1 tau1|tau1| + b1 tau1 (quadratic coefficient; tau1 in the model's normalised momentum units)"}
  b1: {value: 0.0924, unit: N m, source: feedback_manual, note: "main rotor thrust map, linear coefficient"}
  a2: {value: 0.02, unit: N m, source: feedback_manual, note: "tail rotor thrust map M2 = a2 tau2|tau2| + b2 tau2"}
  b2: {value: 0.09, unit: N m, source: feedback_manual, note: "tail rotor thrust map, linear coefficient"}
  Mg_Nm: {value: 0.32, unit: N m, source: feedback_manual, note: "gravity moment amplitude M_FG = Mg sin(psi)"}
  B1psi_Nms: {value: 0.006, unit: N m s/rad, source: feedback_manual, note: "elevation viscous friction"}
  B2psi_Nm: {value: 0.001, unit: N m, source: feedback_manual, note: "elevation Coulomb friction (table unit N m s^2/rad; it multiplies sign(psi')); applied opposing the motion, smoothed tanh(w / 0.01 rad/s)"}
  B1phi_Nms: {value: 0.1, unit: N m s/rad, source: feedback_manual, note: "azimuth viscous friction"}
  B2phi_Nm: {value: 0.01, unit: N m, source: feedback_manual, note: "azimuth Coulomb friction, as B2psi"}
  Kgy_s: {value: 0.05, unit: s/rad, source: scirep2022, note: "gyroscopic moment M_G = Kgy M1 phi' cos(psi). Restatements of the manual's table disagree: 0.05 (Sci Rep 2022) vs 0.5 (JAMRIS 2025); we take 0.05. With 0.5 (plant and stack) seed 0 still tracks elevation (0.012 rad) and keeps the locked azimuth within 0.08 rad, but neither controller brings the azimuth into 0.02 rad within 20 s of the release"}
  k1: {value: 1.1, unit: 1/V, source: feedback_manual, note: "main motor gain, tau1 = k1/(T11 s + T10) u1"}
  k2: {value: 0.8, unit: 1/V, source: feedback_manual, note: "tail motor gain"}
  T11_s: {value: 1.1, unit: s, source: feedback_manual, note: "main motor denominator (time constant T11/T10 = 1.1 s)"}
  T10: {value: 1.0, unit: '1', source: feedback_manual, note: "main motor denominator constant term"}
  T21_s: {value: 1.0, unit: s, source: feedback_manual, note: "tail motor denominator"}
  T20: {value: 1.0, unit: '1', source: feedback_manual, note: "tail motor denominator constant term"}
  Tp_s: {value: 2.0, unit: s, source: feedback_manual, note: "cross-reaction moment pole"}
  T0_s: {value: 3.5, unit: s, source: feedback_manual, note: "cross-reaction moment zero"}
  Kc_Nm: {value: -0.2, unit: N m, source: feedback_manual, note: "cross-reaction moment gain, M_R = Kc (T0 s + 1)/(Tp s + 1) tau1 (main rotor reaction on azimuth)"}
  u_max_V: {value: 2.5, unit: V, source: feedback_manual, note: "input range of both motor drives, +-2.5 V"}
  # ---------------------------------------------------------------- sensors and simulation
  encoder_counts_per_rev: {value: 4096, unit: counts/rev, source: assumed, note: "angle quantisation of both encoders (quadrature of a 1024-line incremental encoder, 1.53e-3 rad); the manual's exact resolution is not in the seed"}
  angle_noise_rad: {value: 0.0005, unit: rad, source: assumed, note: "white noise added before quantisation (mechanical vibration of the beam)"}
  tacho_noise: {value: 0.005, unit: '1', source: assumed, note: "1-sigma noise of the two rotor tachogenerators, in the model's tau units (about 0.5 % of tau at full input); the thesis' TRMS experiment uses all states"}
  plant_dt_s: {value: 0.001, unit: s, source: assumed, note: "fixed RK4 step of the world (10 per 100 Hz stack tick; the rotor lags are ~1 s, friction pole 0.2 s)"}
  perturb_rel: {value: 0.05, unit: '1', source: assumed, note: "exact=False: 1-sigma relative perturbation (clipped at 2 sigma) of I1, I2, a1, b1, a2, b2, Mg, B1psi, B1phi, Kc, k1, k2 in the plant's own copy"}
  # ---------------------------------------------------------------- stack (ARFTC)
  tick_hz: {value: 100, unit: Hz, source: assumed, note: "stack rate (sample time 10 ms, a usual TRMS real-time rate)"}
  ref_wn_radps: {value: 1.2, unit: rad/s, source: thesis002, note: "reference model (s + wn)^-3, relative degree 3 = the plant's (thesis eq 2.6: reference state variable model of the plant's relative degree); wn assumed"}
  lambda_psi_radps: {value: 1.2, unit: rad/s, source: assumed, note: "elevation sliding variable s1 = e'' + 3 lam e' + 3 lam^2 e + lam^3 int e (triple pole at -lam; the integral removes the model's steady bias)"}
  lambda_phi_radps: {value: 1.5, unit: rad/s, source: assumed, note: "azimuth sliding variable s2, as s1 (1.0 left a 0.04 rad Coulomb-friction limit cycle)"}
  smc_beta: {value: [2.0, 3.0], unit: 1/s, source: thesis002, note: "second sliding variable sigma = s' + beta s (second-order sliding mode on s: s, s' -> 0); values assumed (azimuth 3: less friction hunting)"}
  gao_eps: {value: [0.3, 0.3], unit: rad/s^4, source: thesis002, note: "Gao's reaching law sigma' = -eps sat(sigma/delta) - k sigma: eps (value assumed)"}
  gao_k: {value: [4.0, 4.0], unit: 1/s, source: thesis002, note: "Gao's reaching law proportional rate k (value assumed)"}
  gao_delta: {value: [0.1, 0.1], unit: rad/s^3, source: assumed, note: "boundary layer of the sign in Gao's law (sat(sigma/delta) for sign(sigma): keeps the encoder noise in sigma from switching it)"}
  obs_wn_radps: {value: [6.0, 5.0], unit: rad/s, source: assumed, note: "double pole of the model-based angle/rate observers (elevation, azimuth): 4-5x the loop bandwidth, low enough for the encoder quantisation"}
  obs_wd_radps: {value: 1.0, unit: rad/s, source: assumed, note: "pole of the observers' acceleration-error state d (the model's bias; slow, so the encoder noise stays out of e'')"}
  adapt_q: {value: [1.0e-8, 1.0e-8], unit: '1, V^2', source: assumed, note: "random-walk variance per tick of K_hat and u_F_hat in the rotor identifier (Kalman form of the adaptive law u = K v + u_F): small, so the estimates are smooth; abrupt failures are followed through the covariance reset"}
  adapt_q_tau: {value: 0.0003, unit: '1', source: assumed, note: "process-noise sigma per tick of the rotor momentum in those filters (model error of the lag)"}
  adapt_detect_s: {value: 0.2, unit: s, source: assumed, note: "time constant of the innovations' running mean of the change detector"}
  adapt_z: {value: 5.0, unit: '1', source: assumed, note: "change-detector threshold (sigma of that running mean)"}
  adapt_holdoff_s: {value: 1.0, unit: s, source: assumed, note: "no second covariance reset within this time of one (the re-adapting filter's own transient is not a new failure)"}
  adapt_p_reset: {value: 0.05, unit: '1, V^2', source: assumed, note: "variance of K_hat and u_F_hat after a detected change (sigma 0.22: re-adapts within ~0.3 s)"}
  adapt_ctl_tau_s: {value: 0.15, unit: s, source: assumed, note: "low-pass time constant of the estimates used by the inversion v = (u - u_F_hat)/K_hat"}
  lock_K: {value: 0.2, unit: '1', source: assumed, note: "K_hat below it: the actuator has no authority (locked or dead; back above lock_K + 0.3): its integral frozen, its command held near the estimated locked output"}
  probe_V: {value: 0.15, unit: V, source: assumed, note: "while an actuator has no authority its command is the estimated locked output plus a probe_V sine (zero mean; keeps the identifier excited so that the release is seen, without a kick)"}
  probe_period_s: {value: 1.5, unit: s, source: assumed, note: "period of that probe (slower than the 1 s rotor lags would hide it)"}
  # ---------------------------------------------------------------- scenario s002
  t_end_s: {value: 45.0, unit: s, source: assumed, note: "scenario length: 20 s to settle, the 5 s lock, 20 s to converge after the release"}
  ref_psi_rad: {value: 0.2, unit: rad, source: assumed, note: "elevation set-point (needs M1 = Mg sin 0.2; reachable after K = 0.4: max sin(psi) 0.37)"}
  ref_phi_rad: {value: 0.5, unit: rad, source: assumed, note: "azimuth set-point (away from 0 so both axes move; tail trim about -1.4 V there)"}
  ref_step_s: {value: 1.0, unit: s, source: assumed, note: "time of the set-point steps (smoothed by the reference model)"}
  t_fault_s: {value: 20.0, unit: s, source: assumed, note: "failure time T_F (the thesis' T_Fj, unknown to the stack): both axes settled by then; main rotor K = 0.4 from then on, tail locked at its current (trim) input for lock_len_s"}
  K_main: {value: 0.4, unit: '1', source: failure_scenario, note: "main rotor effectiveness after the failure (loses 60 %)"}
  lock_len_s: {value: 5.0, unit: s, source: failure_scenario, note: "tail rotor lock-in-place duration (at its trim value)"}
  conv_band_rad: {value: 0.02, unit: rad, source: assumed, note: "convergence time = last time |e| > band after the event (13 encoder counts; above the Coulomb-friction hunting of the azimuth, ~0.01 rad)"}
  sse_window_s: {value: 5.0, unit: s, source: assumed, note: "steady-state error = mean |e| over the last 5 s of the run"}
