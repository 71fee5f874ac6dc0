# Quadrotor X, 450 mm class (F450-like frame). PX4 quad-X motor order (PX4 airframe 4001,
# "Quadrotor x"), seen from above with X forward:
#   1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW.
name: quad_x4
kind: multirotor
mav_type: 2           # MAV_TYPE_QUADROTOR
description: 1.5 kg quad X, 450 mm wheelbase, 10x4.7 props, 920 KV motors, 3S 5000 mAh
sources:
  - "geometry/order: PX4 airframe reference, Quadrotor x (motor 1 FR CCW, 2 RL CCW, 3 FL CW, 4 RR CW); 450 mm motor-to-motor diagonal -> arm 0.225 m"
  - "props: UIUC Propeller Data Site, APC 10x4.7 SF static C_T ~0.11, C_P ~0.045 -> k_T = C_T rho D^4 / (2 pi)^2 = 1.42e-5, k_Q = C_P rho D^5 / (2 pi)^3 = 2.35e-7"
  - "motors: 2212-class 920 KV outrunner on 3S (as in the DJI F450 kit); resistance_ohm = effective winding + ESC + wiring 0.25 ohm, so full-throttle thrust ~0.83 kg per motor, T/W 2.2 at 3.7 V/cell"
  - "mass/inertia: point masses (4 x 70 g motor+prop at 0.225 m, 4 x 45 g arms, 400 g 3S 5000 mAh pack, 450 g plates+avionics, 190 g gear+GPS mast)"
  - "drag: rotor drag ~0.1 N s/m per kg of thrust (Faessler et al., RA-L 2018, order of magnitude), body C_d A ~0.05 m^2"
mass_kg: 1.5
inertia_kg_m2: [0.013, 0.013, 0.023]
rotors:
  - {position_frd_m: [ 0.1591,  0.1591, -0.03], spin: ccw, lambda0_per_s: 0.1e-5, beta: 0.5}
  - {position_frd_m: [-0.1591, -0.1591, -0.03], spin: ccw, lambda0_per_s: 0.9e-5, beta: 0.5}
  - {position_frd_m: [ 0.1591, -0.1591, -0.03], spin: cw,  lambda0_per_s: 0.5e-5, beta: 0.5}
  - {position_frd_m: [-0.1591,  0.1591, -0.03], spin: cw,  lambda0_per_s: 0.5e-5, beta: 0.5}
reliability: {series: [1, 2, 3, 4]}   # no redundancy: any motor lost fails the system (Theilliol, Zhang, Chamseddine et al.)
motor:
  kt_n_s2_rad2: 1.42e-5
  kq_nm_s2_rad2: 2.35e-7
  kv_rpm_per_v: 920.0
  resistance_ohm: 0.25
  time_constant_s: 0.04
  duty_idle: 0.08
  duty_max: 1.0
battery:
  cells: 3
  capacity_mah: 5000
  c_rating: 25
  internal_resistance_ohm: 0.018
  cell_v_full: 4.2
  cell_v_empty: 3.5
  avionics_current_a: 0.5
  rc_resistance_ohm: 0.0113     # 0.627 R_int, R_d C_d = 32.9 s (Chen & Rincon-Mora short branch, vehicles/battery.py)
  rc_capacitance_f: 2910
drag:
  linear_n_s_m: [0.15, 0.15, 0.20]
  quadratic_n_s2_m2: [0.03, 0.03, 0.06]
  # z: 0.003 body + 0.0076 rotor drag of the hubs swept round by a yaw rate (each rotor's
  # linear drag 0.15/4 N s/m times its radius^2 0.225^2, x 4; the plant applies the linear drag
  # at the CG only): what bounds a relaxed-hover spin to the ~20-25 rad/s real quads show
  rotational_nm_s_rad: [0.002, 0.002, 0.0106]
sensors:
  imu:
    rate_hz: 250
    gyro_noise_rad_s_sqrt_hz: 2.4e-4
    gyro_bias_rw_rad_s2_sqrt_hz: 4.0e-6
    gyro_bias_init_rad_s: 0.005
    accel_noise_m_s2_sqrt_hz: 1.7e-3
    accel_bias_rw_m_s3_sqrt_hz: 4.0e-5
    accel_bias_init_m_s2: 0.05
    source: "Bosch BMI088 data sheet (BST-BMI088-DS001): gyro noise density 0.014 deg/s/sqrt(Hz), accel 175 ug/sqrt(Hz). Turn-on biases = residuals after the autopilot's boot/accel calibration (assumed); bias random walks are not in the data sheet (typical MEMS values, assumed)"
  baro:
    rate_hz: 50
    noise_pa: 1.2
    bias_pa: 50
    source: "TE MS5611-01BA03 data sheet: resolution 0.012 mbar RMS at OSR 4096; absolute accuracy +-1.5 mbar at 25 C taken as 3 sigma"
  gps:
    rate_hz: 10
    delay_s: 0.1
    horizontal_std_m: 1.27
    vertical_std_m: 2.0
    correlation_time_s: 3600
    white_noise_m: 0.05
    velocity_std_m_s: 0.05
    source: "u-blox NEO-M9N data sheet (UBX-19014285): CEP 1.5 m (per-axis sigma = CEP/1.177), velocity 0.05 m/s; vertical sigma, the 1 h Gauss-Markov correlation time and the 0.1 s latency (cf. PX4 EKF2_GPS_DELAY) are assumptions, not data-sheet figures"
  mag:
    rate_hz: 50
    noise_gauss: 0.003
    source: "ST IIS2MDC / LIS3MDL class: ~3 mgauss RMS"
  esc_telemetry: true
gains:
  # Units (ftcstack.control.multirotor): pos_p 1/s; vel p 1/s, i 1/s^2, d -, i_limit m/s^2;
  # att_p 1/s; rate p 1/s (rad/s^2 per rad/s), i 1/s^2, d - (on filtered d(rate)/dt),
  # i_limit rad/s^2. Rate gains act on angular acceleration (torque = J_nom * cmd), tuned for a
  # 50 ms motor lag with inertia +15 %: 1 rad/s roll step settles (5 %) in ~0.23 s.
  pos_p: [0.95, 0.95, 1.0]
  vel_xy: {p: 4.0, i: 0.4, d: 0.4, i_limit: 3.0}
  vel_z: {p: 4.0, i: 3.0, d: 0.0, i_limit: 5.0}
  att_p: [5.0, 5.0, 2.8]
  rate_roll: {p: 20.0, i: 8.0, d: 0.6, i_limit: 20.0}
  rate_pitch: {p: 20.0, i: 8.0, d: 0.6, i_limit: 20.0}
  rate_yaw: {p: 8.0, i: 3.0, d: 0.0, i_limit: 3.0}
