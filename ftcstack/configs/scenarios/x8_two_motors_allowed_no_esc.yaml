name: x8_two_motors_allowed_no_esc
description: >
  X8 hovering at 10 m loses motor 1, then motor 2 five seconds later: a pair the post-fault
  attainable set allows at the airframe's thrust-to-weight. Both isolated correctly within
  0.5 s with ESC telemetry off.
# From ftcstack/allocation/attainable.py pair_table() (tests/test_reallocation.py): with motors 1
# and 2 (the two top ccw rotors of opposite arms) lost, full control remains (healthy T/W 2.25).
airframe: octo_x8_coax
seed: 1
seeds: [1, 2, 3, 4, 5]
overrides:
  esc_telemetry: false
plan:
  - {do: takeoff, altitude_m: 10}
  - {do: hold, duration_s: 25}
  - {do: square, side_m: 10, speed_m_s: 2}
  - {do: land}
faults:
  - {target: motor, instance: 1, kind: "off", at_s: 10, relative_to: hover}
  - {target: motor, instance: 2, kind: "off", at_s: 15, relative_to: hover}
expect:
  isolated_actuators: [1, 2]
  max_detection_delay_s: 0.5
  max_alt_dev_m: 0.5
  max_att_dev_deg: 5.0
  max_pos_dev_m: 1.0
  zero_false_alarms: true
  must_complete: true
  must_land: true
max_time_s: 220
