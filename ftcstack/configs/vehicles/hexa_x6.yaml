# Hexarotor X, 550 mm class. PX4 hexa-X motor order and spin (PX4 airframe 6001,
# "Generic Hexarotor x geometry": CA_ROTOR0..5), seen from above with X forward:
#   1 right CW, 2 left CCW, 3 front-left CW, 4 rear-right CCW, 5 front-right CCW, 6 rear-left CW.
# Going round clockwise from front-right: 5 CCW, 1 CW, 4 CCW, 6 CW, 2 CCW, 3 CW -> the spins
# alternate: this is the PNPNPN configuration (not PPNNPN).
name: hexa_x6
kind: multirotor
mav_type: 13          # MAV_TYPE_HEXAROTOR
description: 2.2 kg hexa X, 550 mm wheelbase, 11x4.7 props, 430 KV motors, 4S 5200 mAh
sources:
  - "geometry/order: PX4 ROMFS airframes/6001_hexa_x (CA_ROTOR0 (0, +r) KM -0.05 = CW, ...), radius 0.275 m as in PX4's hexa_x control-allocation example"
  - "props: UIUC Propeller Data Site, APC 11x4.7 SF static C_T ~0.11, C_P ~0.045 -> k_T = 2.08e-5, k_Q = 3.79e-7"
  - "motors: 3508-class outrunner, 430 KV (between the common 380 and 580 KV windings of e.g. T-Motor MN3508), ~0.12 ohm effective"
  - "mass/inertia: point masses (6 x 80 g motor+prop at 0.275 m, 6 x 30 g arms, 520 g 4S 5200 mAh pack, 600 g plates+avionics, 420 g gear+wiring)"
  - "drag: scaled from the octocopter by mass"
mass_kg: 2.2
inertia_kg_m2: [0.028, 0.028, 0.048]
rotors:
  - {position_frd_m: [ 0.0,     0.275,  -0.04], spin: cw,  lambda0_per_s: 0.5e-5, beta: 0.5}
  - {position_frd_m: [ 0.0,    -0.275,  -0.04], spin: ccw, lambda0_per_s: 0.5e-5, beta: 0.5}
  - {position_frd_m: [ 0.2382, -0.1375, -0.04], spin: cw,  lambda0_per_s: 0.1e-5, beta: 0.5}
  - {position_frd_m: [-0.2382,  0.1375, -0.04], spin: ccw, lambda0_per_s: 0.9e-5, beta: 0.5}
  - {position_frd_m: [ 0.2382,  0.1375, -0.04], spin: ccw, lambda0_per_s: 0.5e-5, beta: 0.5}
  - {position_frd_m: [-0.2382, -0.1375, -0.04], spin: cw,  lambda0_per_s: 1.0e-5, beta: 0.5}
reliability: {series: [1, 2, 3, 4, 5, 6]}   # counted as all in series (Theilliol, Zhang, Chamseddine et al.; no coaxial spare)
motor:
  kt_n_s2_rad2: 2.08e-5
  kq_nm_s2_rad2: 3.79e-7
  kv_rpm_per_v: 430.0
  resistance_ohm: 0.12
  time_constant_s: 0.05
  duty_idle: 0.08
  duty_max: 1.0
battery:
  cells: 4
  capacity_mah: 5200
  c_rating: 25
  internal_resistance_ohm: 0.022
  cell_v_full: 4.2
  cell_v_empty: 3.5
  avionics_current_a: 0.6
  rc_resistance_ohm: 0.0138     # 0.627 R_int, R_d C_d = 32.9 s (Chen & Rincon-Mora short branch, vehicles/battery.py)
  rc_capacitance_f: 2380
drag:
  linear_n_s_m: [0.20, 0.20, 0.28]
  quadratic_n_s2_m2: [0.045, 0.045, 0.08]
  rotational_nm_s_rad: [0.003, 0.003, 0.0045]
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
