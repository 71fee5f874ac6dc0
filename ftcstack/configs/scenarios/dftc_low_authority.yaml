name: dftc_low_authority
description: >
  Quadrotor with motor 1 at 30 % effectiveness flying aggressive legs: authority short of the
  demand, where the DFTC bandwidth cutback (Zhu et al. 2002) has to act. The expectations here
  are the safety floor; the cutback on/off comparison is tests/flight/test_dftc.py's.
airframe: quad_x4
seed: 1
seeds: [1]
plan:
  - {do: takeoff, altitude_m: 10}
  - {do: hold, duration_s: 8}
  - {do: goto, ne_m: [25, 0], altitude_m: 10, speed_m_s: 8}
  - {do: goto, ne_m: [25, 25], altitude_m: 10, speed_m_s: 8}
  - {do: goto, ne_m: [0, 0], altitude_m: 10, speed_m_s: 8}
  - {do: land}
faults:
  - {target: motor, instance: 1, kind: effectiveness, value: 0.3, at_s: 5, relative_to: hover}
expect:
  max_tilt_deg: 60.0
  max_touchdown_m_s: 2.0
  must_land: true
max_time_s: 300
