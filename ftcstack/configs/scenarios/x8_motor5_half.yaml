name: x8_motor5_half
description: >
  X8 hovering at 10 m; motor 5 drops to 50 % effectiveness. The estimate must be within 0.05
  of 0.5 within 2 s and stay there; no other motor blamed.
airframe: octo_x8_coax
seed: 1
seeds: [1, 2]
plan:
  - {do: takeoff, altitude_m: 10}
  - {do: hold, duration_s: 20}
  - {do: land}
faults:
  - {target: motor, instance: 5, kind: effectiveness, value: 0.5, at_s: 10, relative_to: hover}
expect:
  max_estimate_error: 0.05
  max_estimate_settle_s: 2.0
  zero_false_alarms: true
  must_land: true
max_time_s: 120
