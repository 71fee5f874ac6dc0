# Octocopter X8: four arms in X, a coaxial top/bottom rotor pair on each arm (like the Qball-X8
# of REFERENCE.md §003). Motors 1-4 top, 5-8 bottom; motor i+4 sits under motor i.
# Numbering (seen from above, X forward): 1 front-right, 2 rear-left, 3 front-left, 4 rear-right
# (PX4 quad-X order), with the coaxial partner below each.
name: octo_x8_coax
kind: multirotor
mav_type: 14          # MAV_TYPE_OCTOROTOR
description: 2.8 kg coaxial X8, 11x4.7 props, 440 KV motors, 4S 6200 mAh
sources:
  - "props: UIUC Propeller Data Site, APC 11x4.7 SF static C_T ~0.11, C_P ~0.045 -> k_T = C_T rho D^4 / (2 pi)^2, k_Q = C_P rho D^5 / (2 pi)^3"
  - "motors: 3508-class outrunner (e.g. T-Motor MN3508, 380-580 KV windings), 440 KV, ~0.12 ohm effective: T/W 2.25 at 3.7 V/cell with the coaxial loss below"
  - "coaxial loss: each lower rotor works in its upper rotor's wake; thrust_efficiency 0.8 at equal speed (assumed; static tests of coaxial propeller pairs put the lower rotor at roughly 70-85 % of the upper)"
  - "mass/inertia: point masses (8 x 75 g motor+prop at 0.30 m, 650 g 4S 6200 mAh pack, 1.3 kg frame+avionics)"
mass_kg: 2.8
inertia_kg_m2: [0.040, 0.040, 0.070]
rotors:
  - {position_frd_m: [ 0.2121,  0.2121, -0.05], spin: ccw, lambda0_per_s: 1.0e-5, beta: 0.5}
  - {position_frd_m: [-0.2121, -0.2121, -0.05], spin: ccw, lambda0_per_s: 0.5e-5, beta: 0.5}
  - {position_frd_m: [ 0.2121, -0.2121, -0.05], spin: cw,  lambda0_per_s: 0.1e-5, beta: 0.5}
  - {position_frd_m: [-0.2121,  0.2121, -0.05], spin: cw,  lambda0_per_s: 0.5e-5, beta: 0.5}
  - {position_frd_m: [ 0.2121,  0.2121,  0.05], spin: cw,  lambda0_per_s: 1.0e-5, beta: 0.5, thrust_efficiency: 0.8}
  - {position_frd_m: [-0.2121, -0.2121,  0.05], spin: cw,  lambda0_per_s: 0.5e-5, beta: 0.5, thrust_efficiency: 0.8}
  - {position_frd_m: [ 0.2121, -0.2121,  0.05], spin: ccw, lambda0_per_s: 0.1e-5, beta: 0.5, thrust_efficiency: 0.8}
  - {position_frd_m: [-0.2121,  0.2121,  0.05], spin: ccw, lambda0_per_s: 0.5e-5, beta: 0.5, thrust_efficiency: 0.8}
# reliability block diagram (ftcstack.config.ReliabilityBlock): each coaxial pair works while
# either of its motors works, the four arms in series (Theilliol, Zhang, Chamseddine et al., Qball-X8)
reliability: {series: [{parallel: [1, 5]}, {parallel: [2, 6]}, {parallel: [3, 7]}, {parallel: [4, 8]}]}
motor:
  kt_n_s2_rad2: 2.08e-5
  kq_nm_s2_rad2: 3.79e-7
  kv_rpm_per_v: 440.0
  resistance_ohm: 0.12
  time_constant_s: 0.05
  duty_idle: 0.08
  duty_max: 1.0
battery:
  cells: 4
  capacity_mah: 6200
  c_rating: 25
  internal_resistance_ohm: 0.025
  cell_v_full: 4.2
  cell_v_empty: 3.5
  avionics_current_a: 0.6
drag:
  linear_n_s_m: [0.25, 0.25, 0.35]
  quadratic_n_s2_m2: [0.06, 0.06, 0.10]
  rotational_nm_s_rad: [0.004, 0.004, 0.006]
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
    source: "ST IIS2MDC / LIS3MDL class: 3 mgauss RMS"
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
