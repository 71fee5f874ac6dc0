"""Degraded flight after actuator loss : closed loop, lockstep, seeded,
perturbed plants, measured against the plant's truth.

The ``..._known_fault`` tests replace the actuator FDD by a TEST-ONLY oracle that reports the
injected fault after a fixed delay (``ORACLE_DELAY_S``), so they test the control side alone:
the mixer's re-allocation, the attainable set, yaw given up / relaxed hover, the commander's
reaction. The ``..._real_fdd`` tests fly the same with the real FDD bank (seeds 1-3).

Flight: takeoff to 10 m, hold; faults at ``HOLD_BEFORE_S`` after the hold starts (later ones
``dt`` apart); then hold / fly a 10 m square / land as the commander decides.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from ftcstack.config import load_airframe
from ftcstack.harness.sitl import SitlVehicle, square_mission
from ftcstack.topics import LandedState, NavState
from vehicles.base import ActuatorFault, ActuatorFaultKind, WorldConfig

ALT_M = 10.0
HOLD_BEFORE_S = 4.0
ORACLE_DELAY_S = 0.25


class OracleActuatorFdd:
    """TEST ONLY: the real actuator FDD's diagnosis with ``effectiveness_accepted`` replaced by
    the injected truth, ``delay_s`` after each injection (a perfect, slightly late FDD)."""

    def __init__(self, inner, n: int, delay_s: float) -> None:  # noqa: ANN001
        self.inner = inner
        self.delay_us = int(delay_s * 1e6)
        self.known: list[tuple[int, int, float]] = []     # (time_us, index, effectiveness)
        self.n = n

    @property
    def events(self) -> list[str]:
        return self.inner.events

    def tell(self, now_us: int, index: int, effectiveness: float) -> None:
        self.known.append((now_us + self.delay_us, index, effectiveness))

    def step(self, now_us, frame, est, actuator_sp, command, in_air):  # noqa: ANN001, ANN201
        diag = self.inner.step(now_us, frame, est, actuator_sp, command, in_air)
        e = np.ones(self.n)
        for t_us, i, value in self.known:
            if now_us >= t_us:
                e[i] = value
        return dataclasses.replace(diag, effectiveness_accepted=e,
                                   isolated=tuple(int(i) for i in np.flatnonzero(e < 1.0)))


@dataclass
class Flight:
    sim: SitlVehicle
    t_s: np.ndarray
    pos_ned_m: np.ndarray
    euler_rad: np.ndarray
    rate_frd_rad_s: np.ndarray
    armed: np.ndarray
    on_ground: np.ndarray
    vel_down_m_s: np.ndarray
    t_hold_s: float = math.nan
    t_faults_s: list[float] = field(default_factory=list)
    mission_done: bool = False
    events: list[tuple[float, str]] = field(default_factory=list)

    def window(self, t0: float, t1: float) -> np.ndarray:
        return (self.t_s >= t0) & (self.t_s < t1)

    @property
    def touchdown_speed_m_s(self) -> float:
        """Largest true descent speed over the 0.2 s before the first ground contact after the
        first fault (NaN = no touchdown)."""
        after = np.flatnonzero(self.on_ground & (self.t_s > self.t_faults_s[0]))
        if len(after) == 0:
            return math.nan
        t_td = self.t_s[after[0]]
        w = self.window(t_td - 0.2, t_td)
        return float(np.max(self.vel_down_m_s[w])) if w.any() else math.nan

    @property
    def touchdown_speed_h_m_s(self) -> float:
        """Largest true horizontal speed over the 0.2 s before that first ground contact."""
        t_td = self.t_touchdown_s
        if not math.isfinite(t_td):
            return math.nan
        v = np.gradient(self.pos_ned_m[:, :2], self.t_s, axis=0)
        w = self.window(t_td - 0.2, t_td)
        return float(np.max(np.hypot(v[w, 0], v[w, 1]))) if w.any() else math.nan

    @property
    def t_touchdown_s(self) -> float:
        after = np.flatnonzero(self.on_ground & (self.t_s > self.t_faults_s[0]))
        return float(self.t_s[after[0]]) if len(after) else math.nan

    def event_texts(self) -> list[str]:
        return [text for _, text in self.events]


def fly(name: str, seed: int, motors: list[int], *, fault_dt_s: float = 5.0,
        square_after_s: float = math.nan, hold_after_s: float = 10.0,
        max_time_s: float = 120.0, oracle_delay_s: float | None = ORACLE_DELAY_S) -> Flight:
    """Takeoff to ALT_M, hold; motors (1-based) OFF at HOLD_BEFORE_S after the hold started,
    ``fault_dt_s`` apart; ``square_after_s`` after the last fault start a 10 m square (NaN =
    hold), landing when it is done; stop ``hold_after_s`` after the last fault if still flying
    and nothing else asked, or when disarmed after the flight. ``oracle_delay_s`` None = the
    real FDD."""
    airframe = load_airframe(name)
    sim = SitlVehicle(airframe, WorldConfig(seed=seed), log_rate_hz=10.0)
    ap = sim.autopilot
    oracle = None
    if oracle_delay_s is not None:
        oracle = OracleActuatorFdd(ap.fdd.actuators, ap.n_actuators, oracle_delay_s)
        ap.fdd.actuators = oracle
    cmd = ap.commander
    rows: list[tuple] = []
    st = {"phase": "wait", "t_hold": math.nan, "faults": [], "t_end": math.inf}

    def on_tick(s: SitlVehicle) -> None:
        t = s.t_s
        if s.ticks % 5 == 0:
            tr = s.plant.truth()
            rows.append((t, *tr.pos_ned_m, *tr.euler_rad, *tr.rate_frd_rad_s, float(cmd.armed),
                         float(tr.on_ground), tr.vel_ned_m_s[2]))
        phase = st["phase"]
        if phase == "wait" and ap.status.prearm_ok and t > 1.0:
            ok, why = cmd.arm()
            assert ok, why
            ok, why = cmd.takeoff(ALT_M)
            assert ok, why
            st["phase"] = "takeoff"
        elif phase == "takeoff" and cmd.landed_state == LandedState.IN_AIR \
                and cmd.nav_state == NavState.AUTO_LOITER:
            st["t_hold"] = t
            st["phase"] = "hold"
        elif phase == "hold":
            k = len(st["faults"])
            if k < len(motors) and t >= st["t_hold"] + HOLD_BEFORE_S + k * fault_dt_s:
                i = motors[k] - 1
                s.plant.set_actuator_fault(ActuatorFault(i, ActuatorFaultKind.OFF))
                if oracle is not None:
                    oracle.tell(s.now_us, i, 0.0)
                st["faults"].append(t)
            if len(st["faults"]) == len(motors):
                t_last = st["faults"][-1]
                st["phase"] = "after"
                st["t_square"] = t_last + square_after_s
                st["t_end"] = t_last + hold_after_s
        elif phase == "after":
            if cmd.nav_state == NavState.AUTO_LAND or cmd.degraded_landing:
                st["t_end"] = math.inf            # let it land
            elif t >= st.get("t_square", math.nan):
                cmd.set_mission(square_mission(10.0, ALT_M, 2.0))
                ok, why = cmd.start_mission()
                assert ok, why
                st["phase"] = "mission"
                st["t_end"] = math.inf
        elif phase == "mission" and cmd.mission_finished:
            st["mission_done"] = True
            st["phase"] = "done"
            cmd.land()

    def until(s: SitlVehicle) -> bool:
        if st["phase"] in ("after", "mission", "done") and not cmd.armed:
            return True
        return s.t_s >= st["t_end"]

    sim.run(until, max_time_s, on_tick=on_tick)
    a = np.array(rows)
    return Flight(sim, a[:, 0], a[:, 1:4], a[:, 4:7], a[:, 7:10], a[:, 10] > 0.5, a[:, 11] > 0.5,
                  a[:, 12], st["t_hold"], st["faults"], bool(st.get("mission_done")),
                  list(sim.log.events))


def deviations(f: Flight, t0: float, t1: float, ref: int = 0) -> dict[str, float]:
    """Truth deviations over [t0, t1) from the hover before fault ``ref`` (its last 2 s)."""
    pre = f.window(f.t_faults_s[ref] - 2.0, f.t_faults_s[ref])
    w = f.window(t0, t1)
    p0 = f.pos_ned_m[pre].mean(axis=0)
    tilt = np.degrees(np.arccos(np.clip(np.cos(f.euler_rad[:, 0]) * np.cos(f.euler_rad[:, 1]),
                                        -1, 1)))
    return {
        "alt_dev_m": float(np.max(np.abs(f.pos_ned_m[w, 2] - p0[2]))),
        "pos_drift_m": float(np.max(np.hypot(f.pos_ned_m[w, 0] - p0[0], f.pos_ned_m[w, 1] - p0[1]))),
        "att_dev_deg": float(np.max(np.degrees(np.abs(f.euler_rad[w, :2]
                                                        - f.euler_rad[pre, :2].mean(axis=0))))),
        "tilt_max_deg": float(np.max(tilt[w])),
        "yaw_rate_max_rad_s": float(np.max(np.abs(f.rate_frd_rad_s[w, 2]))),
    }


def _assert_landed(f: Flight, max_td_m_s: float) -> None:
    assert not f.sim.autopilot.commander.armed, "did not land and disarm"
    assert 0.0 <= f.touchdown_speed_m_s < max_td_m_s, f.touchdown_speed_m_s


def test_x8_one_motor_off_holds_then_flies_square_known_fault() -> None:
    f = fly("octo_x8_coax", 1, [1], square_after_s=8.0, max_time_s=150.0)
    tf = f.t_faults_s[0]
    d = deviations(f, tf, tf + 8.0)
    print("x8 motor 1 off:", d)
    att = f.sim.autopilot.attainable_set
    assert att.mode == "full" and att.dead.tolist() == [True] + [False] * 7
    assert d["alt_dev_m"] < 0.5 and d["att_dev_deg"] < 5.0 and d["pos_drift_m"] < 1.0, d
    assert not any("given up" in e or "cannot hold" in e for e in f.event_texts())
    assert f.mission_done, "the square was not completed"
    _assert_landed(f, 1.0)


def test_x8_allowed_pair_off_5s_apart_known_fault() -> None:
    # (1, 2): the diagonal top CCW pair, full control by the LP (yaw margin 11 % of healthy)
    # (the square after a fault is flown in the one-motor test; here hold 8 s after the second)
    f = fly("octo_x8_coax", 2, [1, 2], hold_after_s=8.0)
    t1, t2 = f.t_faults_s
    assert t2 - t1 == pytest.approx(5.0, abs=0.01)
    d1, d2 = deviations(f, t1, t2, ref=0), deviations(f, t2, t2 + 8.0, ref=1)
    drift = deviations(f, t1, t2 + 8.0, ref=0)["pos_drift_m"]
    print("x8 motors 1, 2 off:", d1, d2, "drift from the first hover", drift)
    assert f.sim.autopilot.attainable_set.mode == "full"
    assert not any("given up" in e or "cannot hold" in e for e in f.event_texts())
    for d in (d1, d2):
        assert d["alt_dev_m"] < 0.5 and d["att_dev_deg"] < 5.0, d
    assert drift < 1.0
    assert f.sim.autopilot.commander.armed and not f.on_ground[-1]     # still holding


def test_x8_disallowed_pair_gives_up_yaw_holds_and_lands_known_fault() -> None:
    # (1, 7): front-right top CCW + front-left bottom CCW: zero yaw moment unattainable at
    # hover (T/W with zero moments 0.94): yaw given up
    f = fly("octo_x8_coax", 3, [1, 7], hold_after_s=60.0)
    t1 = f.t_faults_s[0]
    assert f.sim.autopilot.attainable_set.mode == "yaw_free"
    assert "yaw control given up, landing" in f.event_texts()
    d = deviations(f, t1, f.t_touchdown_s)
    print("x8 motors 1, 7 off:", d, "touchdown", f.touchdown_speed_m_s)
    assert d["pos_drift_m"] < 2.0, d
    _assert_landed(f, 1.0)


def test_hexa_one_motor_off_gives_up_yaw_holds_and_lands_known_fault() -> None:
    f = fly("hexa_x6", 1, [1], hold_after_s=60.0)
    t1 = f.t_faults_s[0]
    att = f.sim.autopilot.attainable_set
    assert att.mode == "yaw_free" and not att.hover_ok      # PNPNPN, Du et al. 2015
    assert "yaw control given up, landing" in f.event_texts()
    d = deviations(f, t1, f.t_touchdown_s)
    print("hexa motor 1 off:", d, "touchdown", f.touchdown_speed_m_s)
    assert d["pos_drift_m"] < 1.5 and d["tilt_max_deg"] < 15.0, d
    _assert_landed(f, 1.0)


def test_quad_one_motor_off_relaxed_hover_lands_known_fault() -> None:
    # a quad has no redundancy: it tilts from the moment the motor stops until the mixer knows,
    # so the oracle reports after 0.1 s here (ESC telemetry sees a stopped motor that fast)
    f = fly("quad_x4", 1, [1], hold_after_s=60.0, oracle_delay_s=0.1)
    t1 = f.t_faults_s[0]
    assert f.sim.autopilot.attainable_set.mode == "relaxed_hover"
    assert any("relaxed hover, landing" in e for e in f.event_texts())
    d = deviations(f, t1, f.t_touchdown_s)
    spin = f.rate_frd_rad_s[f.window(t1 + 5.0, f.t_touchdown_s), 2]
    print("quad motor 1 off:", d, "touchdown", f.touchdown_speed_m_s,
          "spin", float(np.mean(spin)))
    assert d["tilt_max_deg"] < 35.0, d                      # no flip
    assert 15.0 < float(np.mean(np.abs(spin))) < 30.0       # yaw given up: it spins
    _assert_landed(f, 2.0)


# --------------------------------------------------------------------------- real FDD bank

@pytest.mark.parametrize("seed", [1, 2, 3])
def test_x8_motor1_off_attitude_transient_real_fdd(seed: int) -> None:
    # the real bank isolates motor 1 ~0.13 s after it stops and lowers the accepted
    # effectiveness with the spin-down; the rate integrators give back CA_SHIFT_K of the
    # torque the mixer then makes up (before: 3.8-4.1 deg per axis, 5.2-5.6 tilt vector)
    f = fly("octo_x8_coax", seed, [1], hold_after_s=8.0, oracle_delay_s=None)
    tf = f.t_faults_s[0]
    d = deviations(f, tf, tf + 8.0)
    pre, w = f.window(tf - 2.0, tf), f.window(tf, tf + 8.0)
    de = f.euler_rad[w, :2] - f.euler_rad[pre, :2].mean(axis=0)
    tilt_dev = float(np.degrees(np.max(np.hypot(de[:, 0], de[:, 1]))))
    print(f"x8 seed {seed} motor 1 off, real FDD:", d, "tilt-vector dev", tilt_dev)
    assert f.sim.autopilot.attainable_set.mode == "full"
    assert d["att_dev_deg"] < 3.6 and tilt_dev < 4.8, (d, tilt_dev)
    assert d["alt_dev_m"] < 0.5 and d["pos_drift_m"] < 1.0, d


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_quad_one_motor_off_relaxed_hover_holds_position_real_fdd(seed: int) -> None:
    # relaxed hover with the real bank: no DFTC cutback there, the xy guidance gains halved
    # (MC_RH_KXY), a roll/pitch torque bias off the one-sided axis (MC_RH_BIAS), a 2 s hold
    # before the descent (CA_DEG_HOLD_S); before: 10-16 m drift, touchdown 3-6 m/s sideways
    f = fly("quad_x4", seed, [1], hold_after_s=60.0, oracle_delay_s=None, max_time_s=100.0)
    t1 = f.t_faults_s[0]
    assert f.sim.autopilot.attainable_set.mode == "relaxed_hover"
    d = deviations(f, t1, f.t_touchdown_s)
    settled = deviations(f, t1 + 3.0, f.t_touchdown_s)
    spin = f.rate_frd_rad_s[f.window(t1 + 5.0, f.t_touchdown_s), 2]
    print(f"quad seed {seed} motor 1 off, real FDD:", d, "after 3 s", settled["tilt_max_deg"],
          "touchdown", f.touchdown_speed_m_s, f.touchdown_speed_h_m_s, "spin", float(np.mean(spin)))
    assert d["tilt_max_deg"] < 34.0, d                      # no flip (acceptance 35)
    assert settled["tilt_max_deg"] < 20.0, settled          # the spinning hover settles
    assert d["pos_drift_m"] < 3.0, d                        # holds, then lands near the point
    assert 15.0 < float(np.mean(np.abs(spin))) < 30.0       # yaw given up: it spins
    _assert_landed(f, 1.0)
    assert f.touchdown_speed_h_m_s < 0.8, f.touchdown_speed_h_m_s
