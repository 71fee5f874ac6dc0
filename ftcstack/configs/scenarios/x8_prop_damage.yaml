name: x8_prop_damage
description: >
  X8 hovering at 10 m; motor 7's propeller loses half its thrust at unchanged speed (ESC
  telemetry cannot see it). Detected and isolated to motor 7 within 0.5 s with the
  single-fault bounds, on perturbed plants over 5 seeds.
# motor 7 (the lower rotor of the front-left arm) is meant to be one not used while tuning the
# bank (the bank was tuned on motors 1 and 3).
airframe: octo_x8_coax
seed: 1
seeds: [1, 2, 3, 4, 5]
plan:
  - {do: takeoff, altitude_m: 10}
  - {do: hold, duration_s: 20}
  - {do: square, side_m: 10, speed_m_s: 2}
  - {do: land}
faults:
  - {target: motor, instance: 7, kind: prop_damage, value: 0.5, at_s: 10, relative_to: hover}
expect:
  isolated_actuators: [7]
  max_detection_delay_s: 0.5
  max_alt_dev_m: 0.5
  max_att_dev_deg: 5.0
  max_pos_dev_m: 1.0
  zero_false_alarms: true
  must_complete: true
  must_land: true
max_time_s: 200
