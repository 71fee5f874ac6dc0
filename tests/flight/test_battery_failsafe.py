"""Battery failsafes of the commander: COM_LOW_BAT_ACT levels and the remaining
flight time failsafe (COM_FLTT_*), fed with synthetic BatteryHealth sequences; no plant, no
monitor; the autopilot wiring (the "battery" task) at the end, on a short SITL run."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ftcstack.commander import Commander
from ftcstack.params import ParamRouter, ParamStore
from ftcstack.topics import BatteryHealth, LandedState, NavState, StateEstimate, StatusEvent

G = 9.80665
DT_US = 20_000                      # the commander's 50 Hz


def _est(t_us: int, pos=(0.0, 0.0, 0.0), valid: bool = True) -> StateEstimate:
    z3 = np.zeros(3)
    return StateEstimate(t_us, np.array([1.0, 0, 0, 0]), z3, np.array(pos, float), z3.copy(),
                         z3, z3, z3, np.full(3, 0.2), np.full(3, 0.05), np.full(3, 0.01),
                         np.zeros(3), valid)


def _health(t_us: int, warning: int = 0, remaining_s: float = float("nan"),
            remaining_frac: float = 0.5) -> BatteryHealth:
    nan = float("nan")
    return BatteryHealth(t_us, 15.2, 20.0, np.full(4, nan), remaining_frac, 0.01, remaining_frac,
                         0.05, 1.0, 0.02, 0.02, 1000.0, 15.0, nan, remaining_s, 0.05, 0, nan,
                         nan, remaining_frac, warning, 0)


class Flight:
    """A commander flown with a perfect follower (position = setpoint, integrated velocity
    where the setpoint leaves position free) at 50 Hz; ``battery(t_us)`` gives the health fed
    to battery_check every ``bat_every`` commander steps."""

    def __init__(self, params: ParamStore | None = None) -> None:
        self.params = params or ParamStore()
        self.params.set("COM_SPOOLUP_TIME", 0.0)
        self.c = Commander(self.params, 2.0 * G)
        self.router = ParamRouter(self.params)          # later sets reach the commander's parts
        for role, stage in self.c.param_stages().items():
            self.router.register(role, stage)
        self.t = 0
        self.pos = np.zeros(3)
        self.c.update_estimate(0, _est(0))

    def step(self, thrust: float = 2.0 * G) -> None:
        self.t += DT_US
        if self.pos[2] >= 0.0 and self.c._landing:
            thrust = 0.1 * 2.0 * G                       # on the ground: the thrust ramps down
        sp = self.c.step(self.t, _est(self.t, self.pos), thrust)
        if sp is not None:
            p, v = sp.pos_ned_m, sp.vel_ned_m_s
            self.pos = np.where(np.isfinite(p), p, self.pos + np.nan_to_num(v) * DT_US * 1e-6)
            if self.pos[2] > 0.0:
                self.pos[2] = 0.0

    def take_off(self, alt: float = 20.0) -> None:
        assert self.c.arm()[0]
        assert self.c.takeoff(alt)[0]
        while self.c.landed_state != LandedState.IN_AIR and self.t < 60e6:
            self.step()
        assert self.c.nav_state == NavState.AUTO_LOITER

    def place(self, pos) -> None:
        """Teleport the hold point (a vehicle holding far from home)."""
        self.pos = np.array(pos, float)
        self.c._hold_pos = self.pos.copy()
        self.c._segment = None
        self.c.update_estimate(self.t, _est(self.t, self.pos))

    def run(self, seconds: float, battery, bat_every: int = 5) -> None:
        n = int(round(seconds * 1e6 / DT_US))
        for k in range(n):
            self.step()
            if k % bat_every == 0:
                self.c.battery_check(self.t, battery(self.t))

    def battery_events(self) -> list[StatusEvent]:
        return [e for e in self.c.events if str(e).startswith(("Battery", "Remaining flight time"))]


# ---------------------------------------------------------------------- levels
@pytest.mark.parametrize("act, crit_state, emerg_state, emerg_text", [
    (0, NavState.AUTO_LOITER, NavState.AUTO_LOITER, "land as soon as possible"),
    (1, NavState.AUTO_RTL, NavState.AUTO_RTL, "already returning"),
    (2, NavState.AUTO_LAND, NavState.AUTO_LAND, "already landing"),
    (3, NavState.AUTO_RTL, NavState.AUTO_LAND, ": Land"),
])
def test_low_critical_emergency_follow_com_low_bat_act(act, crit_state, emerg_state, emerg_text) -> None:
    f = Flight()
    f.params.set("COM_LOW_BAT_ACT", act)
    f.params.set("COM_FLTT_LOW_ACT", 0)
    f.take_off(20.0)
    f.place((200.0, 0.0, -20.0))
    level = {"w": 0}
    f.run(2.0, lambda t: _health(t, level["w"], remaining_frac=0.6))
    assert f.battery_events() == []
    level["w"] = 1
    f.run(3.0, lambda t: _health(t, level["w"], remaining_frac=0.14))
    ev = f.battery_events()
    assert len(ev) == 1 and ev[0].startswith("Battery low (14 % left)")
    assert ev[0].severity == 4                           # MAV_SEVERITY_WARNING
    assert f.c.nav_state == NavState.AUTO_LOITER          # low only warns
    level["w"] = 2
    f.run(3.0, lambda t: _health(t, level["w"], remaining_frac=0.06))
    ev = f.battery_events()
    assert len(ev) == 2 and ev[1].startswith("Battery critical (6 % left)")
    assert ev[1].severity == 2                           # MAV_SEVERITY_CRITICAL
    assert f.c.nav_state == crit_state
    assert (f.c.failsafe == "battery critical") == (act != 0)
    level["w"] = 3
    f.run(3.0, lambda t: _health(t, level["w"], remaining_frac=0.04))
    ev = f.battery_events()
    assert len(ev) == 3 and ev[2].startswith("Battery emergency (4 % left)") and emerg_text in ev[2]
    assert ev[2].severity == 2
    assert f.c.nav_state == emerg_state
    assert f.c._landing == (act in (2, 3))
    # the levels stay: no more texts while the monitor keeps reporting (or recovers a level)
    f.run(3.0, lambda t: _health(t, 2, remaining_frac=0.06))
    assert len(f.battery_events()) == 3 and f.c.battery_level == 3


def test_a_level_must_hold_for_the_debounce_time() -> None:
    f = Flight()
    f.params.set("COM_LOW_BAT_ACT", 3)
    f.params.set("COM_BAT_DEB_S", 2.0)
    f.take_off(10.0)
    # one emergency sample in a healthy stream: nothing
    f.run(5.0, lambda t: _health(t, 3 if 2.0e6 < t - f.c.takeoff_time_us < 2.15e6 else 0))
    f.run(1.0, lambda t: _health(t, 0))
    assert f.battery_events() == [] and f.c.nav_state == NavState.AUTO_LOITER
    # 1.5 s of critical (under the 2 s debounce), then ok again: nothing
    t0 = f.t
    f.run(4.0, lambda t: _health(t, 2 if t - t0 < 1.5e6 else 0))
    assert f.battery_events() == []
    # held: acted on after 2 s (the samples come every 0.1 s)
    t0 = f.t
    f.run(4.0, lambda t: _health(t, 2))
    assert len(f.battery_events()) == 1 and f.c.nav_state == NavState.AUTO_RTL
    # a straight jump ok -> emergency is one text, straight to the emergency action
    g = Flight()
    g.params.set("COM_LOW_BAT_ACT", 3)
    g.take_off(10.0)
    g.run(3.0, lambda t: _health(t, 3, remaining_frac=0.03))
    ev = g.battery_events()
    assert len(ev) == 1 and ev[0].startswith("Battery emergency") and g.c._landing


def test_on_the_ground_levels_only_warn_and_follow_the_monitor() -> None:
    f = Flight()
    f.params.set("COM_LOW_BAT_ACT", 2)
    f.c.update_estimate(0, _est(0))
    for k in range(40):
        f.t += 100_000
        f.c.update_estimate(f.t, _est(f.t))
        f.c.battery_check(f.t, _health(f.t, 2, remaining_frac=0.06))
    ev = f.battery_events()
    assert len(ev) == 1 and ev[0] == "Battery critical (6 % left)"
    assert not f.c.armed and f.c.nav_state == NavState.AUTO_LOITER
    # disarmed, the level follows the monitor down (a charged pack swapped in) and may rise again
    for _ in range(30):
        f.t += 100_000
        f.c.battery_check(f.t, _health(f.t, 0))
    assert f.c.battery_level == 0
    for _ in range(30):
        f.t += 100_000
        f.c.battery_check(f.t, _health(f.t, 1, remaining_frac=0.12))
    assert len(f.battery_events()) == 2


def test_return_without_a_position_becomes_a_landing() -> None:
    f = Flight()
    f.params.set("COM_LOW_BAT_ACT", 1)
    f.take_off(10.0)
    f.c.position_lost = True
    f.run(3.0, lambda t: _health(t, 2))
    assert f.c._landing and f.c.nav_state == NavState.AUTO_LAND
    assert f.battery_events()[-1].endswith(": Land")


# ---------------------------------------------------------------------- time to home
def test_time_to_home_matches_a_hand_computation() -> None:
    p = ParamStore()
    for name, v in (("RTL_RETURN_ALT", 30.0), ("MPC_Z_V_AUTO_UP", 2.0), ("MPC_ACC_VERT", 1.0),
                    ("MPC_XY_CRUISE", 5.0), ("MPC_ACC_HOR", 2.5), ("MPC_Z_V_AUTO_DN", 1.5),
                    ("MPC_LAND_SPEED", 0.5), ("MPC_LAND_CRWL", 0.3), ("MPC_LAND_ALT1", 10.0),
                    ("MPC_LAND_ALT2", 5.0), ("MPC_LAND_ALT3", 1.0), ("LNDMC_TRIG_TIME", 1.0)):
        assert p.set(name, v) is None
    c = Commander(p, 2.0 * G)
    c.update_estimate(0, _est(0, (300.0, 400.0, -20.0)))
    # climb 10 m: 2 s accelerating (2 m), 3 s at 2 m/s (6 m), 2 s braking (2 m) = 7 s
    # cruise 500 m at 5 m/s, a = 2.5: 2 s (5 m) + 98 s (490 m) + 2 s (5 m) = 102 s
    # descent 30 m: 20 m at 1.5 (13.33 s), 5 m blend 1.5 -> 0.5 (ln 3 * 5 / 1 = 5.493 s),
    # 4 m at 0.5 (8 s), 1 m at 0.3 (3.333 s); land detector 0.35 + 1.0
    expected = 7.0 + 102.0 + 20 / 1.5 + 5.0 * math.log(3.0) + 8.0 + 1 / 0.3 + 1.35
    assert c.time_to_home_s() == pytest.approx(expected, rel=1e-9)
    # already above the RTL altitude: no climb, the descent from where it is
    c.update_estimate(0, _est(0, (0.0, 0.0, -40.0)))
    assert c.time_to_home_s() == pytest.approx(30 / 1.5 + 5.0 * math.log(3.0) + 8.0 + 1 / 0.3 + 1.35)
    # the landing time equals a fine numerical integral of the descent profile
    h = np.linspace(0.0, 25.0, 250_001)
    v = np.array([c.landing_descent_speed(x) for x in h[:-1] + 0.5 * (h[1] - h[0])])
    assert c.landing_time_s(25.0) == pytest.approx(float(np.sum(np.diff(h) / v)) + 1.35, rel=1e-6)


def _far_flight(act: int = 3, margin: float = 60.0, arm_s: float = 30.0) -> Flight:
    f = Flight()
    f.params.set("COM_FLTT_LOW_ACT", act)
    f.params.set("COM_FLTT_MARGIN", margin)
    f.params.set("COM_FLTT_ARM_S", arm_s)
    f.params.set("COM_LOW_BAT_ACT", 0)
    f.take_off(20.0)
    return f


def test_time_based_return_when_the_remaining_time_is_short() -> None:
    f = _far_flight(margin=60.0, arm_s=20.0)
    f.run(20.0, lambda t: _health(t, remaining_s=900.0))   # past COM_FLTT_ARM_S
    f.place((600.0, 0.0, -20.0))
    needed = f.c.time_to_home_s()
    assert 150.0 < needed < 250.0                           # 600 m at 5 m/s + climb + descent
    threshold = needed + 60.0
    # the prediction falls 1 s per second from threshold + 10 s: trips 10 s + debounce later
    t0 = f.t
    fired_at = {}

    def battery(t):
        if f.c.nav_state == NavState.AUTO_RTL and "t" not in fired_at:
            fired_at["t"] = (t - t0) * 1e-6
        return _health(t, remaining_s=threshold + 10.0 - (t - t0) * 1e-6)

    f.run(20.0, battery)
    ev = f.battery_events()
    assert len(ev) == 1 and ev[0].startswith("Remaining flight time low") and ev[0].endswith(": Return")
    assert ev[0].severity == 2
    assert f.c.failsafe == "flight time low" and f.c.fltt_fired
    deb = f.params["COM_BAT_DEB_S"]
    assert 10.0 + deb - 0.2 <= fired_at["t"] <= 10.0 + deb + 0.3
    # no repeat while returning, however short the prediction gets
    f.run(10.0, lambda t: _health(t, remaining_s=5.0))
    assert len(f.battery_events()) == 1 and f.c.nav_state == NavState.AUTO_RTL


def test_no_time_failsafe_while_climbing_out_or_in_the_first_arm_seconds() -> None:
    f = Flight()
    f.params.set("COM_FLTT_LOW_ACT", 3)
    f.params.set("COM_FLTT_ARM_S", 30.0)
    assert f.c.arm()[0] and f.c.takeoff(20.0)[0]
    # the takeoff draws a current spike: the monitor's prediction is far too short meanwhile
    takeoff_us = f.c.takeoff_time_us
    while f.c.landed_state == LandedState.TAKEOFF:
        f.step()
        f.c.battery_check(f.t, _health(f.t, remaining_s=20.0))
    assert f.battery_events() == [] and f.c.nav_state == NavState.AUTO_LOITER
    climb_s = (f.t - takeoff_us) * 1e-6
    assert climb_s < 30.0
    f.run(30.0 - climb_s - 0.1, lambda t: _health(t, remaining_s=20.0))
    assert f.battery_events() == [] and f.c.nav_state == NavState.AUTO_LOITER
    # past COM_FLTT_ARM_S a persisting short prediction acts (after the debounce)
    f.run(3.0, lambda t: _health(t, remaining_s=20.0))
    assert len(f.battery_events()) == 1 and f.c.nav_state == NavState.AUTO_RTL


def test_a_single_spike_or_a_nan_prediction_never_triggers() -> None:
    f = _far_flight(arm_s=5.0)
    f.place((400.0, 0.0, -20.0))
    f.run(6.0, lambda t: _health(t, remaining_s=2000.0))
    t0 = f.t
    # one sample 30 s, the rest 2000 s; then 1.9 s of 30 s (under the 2 s debounce); NaN
    f.run(5.0, lambda t: _health(t, remaining_s=30.0 if 1.0e6 <= t - t0 < 1.1e6 else 2000.0))
    t0 = f.t
    f.run(5.0, lambda t: _health(t, remaining_s=30.0 if t - t0 < 1.9e6 else 2000.0))
    f.run(5.0, lambda t: _health(t, remaining_s=float("nan")))
    assert f.battery_events() == [] and f.c.nav_state == NavState.AUTO_LOITER


def test_warn_only_mode_warns_once_per_flight_and_keeps_flying() -> None:
    f = _far_flight(act=1, arm_s=5.0)
    f.place((400.0, 0.0, -20.0))
    f.run(6.0, lambda t: _health(t, remaining_s=2000.0))
    f.run(10.0, lambda t: _health(t, remaining_s=30.0))
    ev = f.battery_events()
    assert len(ev) == 1 and "Remaining flight time low" in ev[0] and not ev[0].endswith("Return")
    assert f.c.nav_state == NavState.AUTO_LOITER and f.c.failsafe == ""
    # off: nothing at all
    g = _far_flight(act=0, arm_s=5.0)
    g.place((400.0, 0.0, -20.0))
    g.run(15.0, lambda t: _health(t, remaining_s=1.0))
    assert g.battery_events() == []


def test_no_time_failsafe_when_already_returning() -> None:
    f = _far_flight(arm_s=5.0)
    f.place((400.0, 0.0, -20.0))
    f.run(6.0, lambda t: _health(t, remaining_s=2000.0))
    assert f.c.return_to_launch()[0]
    f.run(5.0, lambda t: _health(t, remaining_s=10.0))
    assert f.battery_events() == []


def test_time_failsafe_brings_the_vehicle_home_and_lands() -> None:
    """The whole Return after the time failsafe, commander only: home, landed, disarmed,
    before the predicted end of discharge (the prediction counting down in real time)."""
    f = _far_flight(margin=60.0, arm_s=5.0)
    f.params.set("RTL_RETURN_ALT", 30.0)
    f.run(6.0, lambda t: _health(t, remaining_s=2000.0))
    f.place((300.0, -200.0, -20.0))
    needed = f.c.time_to_home_s()
    eod_us = f.t + int((needed + 60.0 + 5.0) * 1e6)       # true end of discharge
    landed_at = {}

    def battery(t):
        if f.c.landed_state == LandedState.ON_GROUND and "t" not in landed_at:
            landed_at["t"] = t
        return _health(t, remaining_s=max(0.0, (eod_us - t) * 1e-6))

    for _ in range(int((needed + 120.0) / 1.0)):
        f.run(1.0, battery, bat_every=5)
        if not f.c.armed:
            break
    ev = f.battery_events()
    assert len(ev) == 1 and ev[0].endswith(": Return") and not f.c.armed
    assert not f.c.fltt_fired                           # re-armed for the next flight
    assert np.hypot(f.pos[0], f.pos[1]) < 1.0
    # landed with the reserve left (the commander's own time estimate was right to ~ seconds)
    reserve = (eod_us - landed_at["t"]) * 1e-6
    print(f"\ntime failsafe: Return needed {needed:.1f} s (estimate), landed with {reserve:.1f} s "
          f"to the end of discharge (margin {f.params['COM_FLTT_MARGIN']:.0f} s)")
    assert 55.0 < reserve < 75.0, reserve


# ---------------------------------------------------------------------- robustness
def test_bad_health_values_do_not_raise() -> None:
    f = _far_flight(arm_s=0.0)
    bad = dataclasses.replace(_health(f.t), warning=7, remaining_s=float("inf"),
                              remaining_frac=float("nan"))
    f.c.battery_check(f.t, bad)
    f.c.battery_check(f.t + 3_000_000, bad)
    assert f.c.battery_level == 3                       # clamped to emergency
    f.c.battery_check(f.t, dataclasses.replace(bad, warning=-2))
    f.c.battery_check(f.t, object())                    # no fields at all: ok level, no time


# ---------------------------------------------------------------------- autopilot wiring
def test_the_battery_task_feeds_the_commander() -> None:
    """The autopilot's "battery" task (after fdd, every tick) runs the monitor on the power
    module's readings and hands each new BatteryHealth to the commander: a pack at 12 % is
    announced once (a log event without MAVLink), the commander's level is the monitor's."""
    from ftcstack.autopilot import MultirotorAutopilot
    from ftcstack.config import load_airframe
    from ftcstack.harness.sitl import SitlVehicle
    from vehicles.base import BatteryWorld, WorldConfig

    names = [row[0] for row in MultirotorAutopilot.TASK_TABLE]
    assert names.index("battery") == names.index("fdd") + 1
    assert MultirotorAutopilot.TASK_TABLE[names.index("battery")][1] is None     # every tick
    sim = SitlVehicle(load_airframe("quad_x4"), WorldConfig(battery=BatteryWorld(initial_soc=0.12)))
    stamps = set()
    for _ in range(int(6.0 * 1e6 / sim.tick_us)):
        sim.tick()
        h = sim.autopilot.battery_health
        if h is not None:
            stamps.add(h.timestamp_us)
    h = sim.autopilot.battery_health
    assert len(stamps) > 50                          # a new health ~10 times a second (6 s)
    assert h.warning >= 1 and sim.autopilot.commander.battery_level == h.warning
    texts = [text for _, text in sim.log.events if text.startswith("Battery")]
    assert len(texts) == 1 and texts[0].startswith(f"Battery {Commander.LEVEL_NAMES[h.warning]}")
