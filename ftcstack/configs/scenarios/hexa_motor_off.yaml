name: hexa_motor_off
description: >
  Hexarotor hovering at 10 m; motor 1 off. Position held within 1.5 m (yaw may be given up,
  as the PNPNPN spin order requires), then it lands safely.
airframe: hexa_x6
seed: 1
seeds: [1, 2]
plan:
  - {do: takeoff, altitude_m: 10}
  - {do: hold, duration_s: 25}
  - {do: land, timeout_s: 240}
faults:
  - {target: motor, instance: 1, kind: "off", at_s: 10, relative_to: hover}
expect:
  isolated_actuators: [1]
  max_pos_dev_m: 1.5
  max_tilt_deg: 35.0
  max_touchdown_m_s: 1.0     # "lands safely": our choice of bound
  zero_false_alarms: true
  must_land: true
max_time_s: 300
