name: no_fault_turbulence_10min
description: >
  No fault: 10 minutes of X8 flight (squares and holds) in a steady wind with turbulence and a
  gust, perturbed plant. Zero false detections over 5 seeds.
airframe: octo_x8_coax
seed: 1
seeds: [1, 2, 3, 4, 5]
world:
  wind:
    steady_ned_m_s: [3.0, 1.0, 0.0]
    turbulence_std_m_s: 1.5
    turbulence_length_m: 50.0
    gust: {start_s: 200.0, duration_s: 3.0, peak_ned_m_s: [0.0, 5.0, 0.0]}
plan:
  - {do: takeoff, altitude_m: 10}
  - {do: square, side_m: 20, speed_m_s: 2}
  - {do: hold, duration_s: 60}
  - {do: square, side_m: 20, speed_m_s: 3}
  - {do: hold, duration_s: 60}
  - {do: square, side_m: 20, speed_m_s: 2}
  - {do: hold, duration_s: 60}
  - {do: square, side_m: 20, speed_m_s: 3}
  - {do: hold, duration_s: 60}
  - {do: square, side_m: 20, speed_m_s: 2}
  - {do: hold, duration_s: 150}       # > 600 s airborne in all
  - {do: land}
expect:
  isolated_actuators: []
  isolated_sensors: []
  zero_false_alarms: true
  must_complete: true
  must_land: true
max_time_s: 800
