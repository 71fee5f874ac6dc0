name: x8_patrol_until_failsafe
description: >
  Time-based battery failsafe: an octocopter X8 takes off with a partly charged pack
  (SoC 0.6, to keep the flight short: at the X8's ~18 A hover load the 3.5 V/cell cut-off comes
  at SoC ~0.2, so ~0.4 is usable) and patrols a 40 m square centred 150 m north of home at 5 m/s,
  20 m up, lap after lap, until the commander's remaining-flight-time failsafe
  (COM_FLTT_LOW_ACT 3) finds the predicted remaining time below the time to return and land plus
  COM_FLTT_MARGIN and returns it. It must land at home (< 2 m) with the true and the estimated SoC
  above the critical level (BAT_CRIT_THR of the usable charge), the flight-time failsafe first
  (the level failsafes, COM_LOW_BAT_ACT 3, stay armed behind it) and never during the takeoff.
airframe: octo_x8_coax
seed: 1
seeds: [1]
params:
  COM_FLTT_LOW_ACT: 3            # Return when the remaining flight time gets short (default)
  COM_LOW_BAT_ACT: 3             # Return at critical, land at emergency (PX4 semantics)
world:
  battery: {initial_soc: 0.6}
plan:
  - {do: takeoff, altitude_m: 20}
  - {do: patrol, side_m: 40, speed_m_s: 5, altitude_m: 20, centre_ne_m: [150, 0], until: failsafe}
expect:
  battery_failsafe: flight_time
  land_above_critical: true
  max_home_distance_m: 2.0
  must_land: true
  must_complete: true
max_time_s: 1200
