name: x8_two_motors_disallowed
description: >
  X8 hovering at 10 m loses motors 1 and 7 (5 s apart): a pair the post-fault attainable set
  does not allow with full control. Yaw is given up, position held within 2 m, it lands.
# From ftcstack/allocation/attainable.py pair_table() (tests/test_reallocation.py): losing
# 1 and 7 (top front-right ccw, bottom front-left ccw) leaves hover possible only with yaw free.
# The plan asks to land after the hold; if the stack lands by itself earlier the hold
# step ends there (must_complete is not asked).
airframe: octo_x8_coax
seed: 1
seeds: [1, 2, 3]
plan:
  - {do: takeoff, altitude_m: 10}
  - {do: hold, duration_s: 30}
  - {do: land, timeout_s: 240}
faults:
  - {target: motor, instance: 1, kind: "off", at_s: 10, relative_to: hover}
  - {target: motor, instance: 7, kind: "off", at_s: 15, relative_to: hover}
expect:
  isolated_actuators: [1, 7]
  max_pos_dev_m: 2.0
  max_tilt_deg: 35.0
  max_touchdown_m_s: 2.0
  zero_false_alarms: true
  must_land: true
max_time_s: 300
