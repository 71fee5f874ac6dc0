name: quad_motor_off
description: >
  Quadrotor X4 hovering at 10 m; motor 1 off. Relaxed hover (yaw given up, let spin, position
  kept), no flip (tilt < 35 deg), then it lands with touchdown < 2 m/s.
airframe: quad_x4
seed: 1
seeds: [1, 2]
plan:
  - {do: takeoff, altitude_m: 10}
  - {do: hold, duration_s: 20}
  - {do: land, timeout_s: 240}
faults:
  - {target: motor, instance: 1, kind: "off", at_s: 10, relative_to: hover}
expect:
  isolated_actuators: [1]
  max_tilt_deg: 35.0
  max_touchdown_m_s: 2.0
  zero_false_alarms: true
  must_land: true
max_time_s: 300
