name: gps_loss
description: >
  X8 hovering at 10 m loses GPS for good. Detected and isolated to the GPS; the vehicle holds
  altitude and heading, warns, and lands on the stack's timeout.
airframe: octo_x8_coax
seed: 1
seeds: [1, 2]
plan:
  - {do: takeoff, altitude_m: 10}
  - {do: hold, duration_s: 10}
  - {do: wait_landed, timeout_s: 300}   # the stack must land by itself
faults:
  - {target: gps, kind: loss, at_s: 12, relative_to: hover}   # in the wait_landed step
expect:
  isolated_actuators: []
  isolated_sensors: [gps]
  max_alt_dev_m: 1.0         # "holds altitude": our choice of bound
  max_yaw_dev_deg: 10.0      # "holds heading": likewise
  max_touchdown_m_s: 1.5
  zero_false_alarms: true
  must_complete: true        # the wait_landed step ends with the stack's own landing
  must_land: true
max_time_s: 400
