name: hexa_circle_endurance
description: >
  The battery PHM mission of Theilliol, Zhang, Chamseddine et al. (UAV-testbed lecture notes):
  hexarotor on a circle of radius 500 m at 20 m
  altitude with the 4S 6200 mAh 25 C pack, flown lap after lap until the TRUE terminal voltage
  under load reaches the cut-off (4 x 3.5 V), then landed where it is. The monitor starts from an
  initial SoC guess 20 % off (BAT_SOC_INIT 0.8, truth 1.0) and the power module reads the current
  5 % high from boot (battery_sensor gain). Checks: EKF SoC error < 0.03 after 60 s, every
  endurance prediction from 25 % of the flight on within 5 % of the true endurance (takeoff ->
  cut-off), no battery failsafe (both are set to warn / off here so that they cannot end the
  flight before the cut-off: COM_LOW_BAT_ACT 0, COM_FLTT_LOW_ACT 0), landed.
  Flown as an orbit (the commander's MAV_CMD_DO_ORBIT: a smooth circle at constant speed, no
  stop-and-go), one lap ~20 min as in §003 ("finished in 20 min before the safe voltage
  threshold"): 2 pi 500 m / v = 1200 s gives v = 2.62 m/s, flown at 2.6 m/s (1208 s a lap). The
  pack lasts longer than a lap at this load, so the flight goes on into a second lap.
airframe: hexa_x6
seed: 1
seeds: [1]
overrides:
  battery.capacity_mah: 6200     # the §003 pack (hexa_x6 ships a 5200 mAh)
params:
  COM_LOW_BAT_ACT: 0             # warn only: the flight goes on to the true cut-off
  COM_FLTT_LOW_ACT: 0            # remaining-flight-time failsafe off, same reason
  BAT_SOC_INIT: 0.8              # the EKF's initial SoC guess, 20 % below the truth
world:
  battery: {initial_soc: 1.0}    # a fresh, fully charged pack (SoH 1)
plan:
  - {do: takeoff, altitude_m: 20}
  - {do: circle, radius_m: 500, speed_m_s: 2.6, altitude_m: 20, until: cutoff}
  - {do: land}
faults:
  - {target: battery_sensor, kind: gain, vector: [1.0, 1.05], at_s: 0, label: "power module current +5 %"}
expect:
  max_soc_error: 0.03
  soc_error_from_s: 60
  max_endurance_error: 0.05
  endurance_from_frac: 0.25
  battery_failsafe: none
  must_land: true
  must_complete: true
max_time_s: 2400
log_rate_hz: 10                # the monitor publishes at 10 Hz; 20+ min of flight
