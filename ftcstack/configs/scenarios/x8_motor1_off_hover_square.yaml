name: x8_motor1_off_hover_square
description: >
  Octocopter X8 hovering at 10 m; motor 1 off 10 s after the takeoff ends. It must be detected
  and isolated to motor 1 within 0.5 s, hold altitude (0.5 m), attitude (5 deg) and position
  (1 m), then fly a square and land.
airframe: octo_x8_coax
seed: 1
seeds: [1, 2, 3, 4, 5]
plan:
  - {do: takeoff, altitude_m: 10}
  - {do: hold, duration_s: 20}
  - {do: square, side_m: 10, speed_m_s: 2}
  - {do: land}
faults:
  - {target: motor, instance: 1, kind: "off", at_s: 10, relative_to: hover}
expect:
  isolated_actuators: [1]
  max_detection_delay_s: 0.5
  max_alt_dev_m: 0.5
  max_att_dev_deg: 5.0
  max_pos_dev_m: 1.0
  zero_false_alarms: true
  must_complete: true
  must_land: true
max_time_s: 200
