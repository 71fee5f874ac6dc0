name: gyro_bias_step
description: >
  X8 hovering at 10 m; the gyro's roll axis steps by 0.05 rad/s. Detected and isolated to the
  gyro; the estimator compensates or excludes it and the vehicle keeps flying its plan.
airframe: octo_x8_coax
seed: 1
seeds: [1, 2]
plan:
  - {do: takeoff, altitude_m: 10}
  - {do: hold, duration_s: 30}
  - {do: square, side_m: 10, speed_m_s: 2}
  - {do: land}
faults:
  - {target: gyro, kind: bias_step, vector: [0.05, 0.0, 0.0], at_s: 10, relative_to: hover}
expect:
  isolated_actuators: []
  isolated_sensors: [gyro]
  max_pos_dev_m: 2.0         # "keeps flying": our choice of bound
  max_att_dev_deg: 10.0      # likewise
  zero_false_alarms: true
  must_complete: true
  must_land: true
max_time_s: 220
