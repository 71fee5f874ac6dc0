"""The commander's failsafes: one table of conditions, the action each takes and the parameter
that selects it (PX4's ``Failsafe`` with its ``*_ACT`` parameters).

Each check returns :class:`Decision` s (the STATUSTEXT, the action, the reason recorded in
``failsafe``); the commander posts the event and then flies the action ("hold", "rtl" -- a
Return that is impossible becomes a Land -- or "land"). Debounce timers and the "once per
flight" flags live here; the vehicle state comes in as the shared
:class:`~ftcstack.commander.state.CommanderState`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import ClassVar, NamedTuple

import numpy as np

from ftcstack.commander.state import CommanderState
from ftcstack.params import ParamStage
from ftcstack.topics import LandedState, NavState, StatusEvent

#: STATUSTEXT severities of the battery events (MAV_SEVERITY)
SEV_CRITICAL, SEV_WARNING = 2, 4
LEVEL_NAMES = ("ok", "low", "critical", "emergency")
#: action -> the word in a STATUSTEXT
ACTION_LABEL = {"hold": "Hold", "rtl": "Return", "land": "Land"}


@dataclass(frozen=True, slots=True)
class FailsafeRow:
    """One failsafe: its name, the condition, the parameter that selects the action ('' =
    fixed) and the action of each of its values (absent = warn only)."""

    name: str
    condition: str
    param: str
    actions: Mapping[int, str]
    fixed: str = ""

    def action(self, params: Mapping[str, float]) -> str:
        return self.actions.get(int(params[self.param]), "") if self.param else self.fixed


#: the one table of failsafes (thresholds in the condition column are parameters too)
FAILSAFE_TABLE: tuple[FailsafeRow, ...] = (
    FailsafeRow("datalink", "GCS heartbeat lost, in flight", "NAV_DLL_ACT",
                {1: "hold", 2: "rtl", 3: "land"}),
    FailsafeRow("offboard", "no offboard setpoint for COM_OF_LOSS_T in Offboard", "COM_OBL_ACT",
                {0: "land", 1: "hold", 2: "rtl"}),
    FailsafeRow("position", "GPS lost or isolated for COM_POS_LOSS_T in the air", "", {},
                fixed="land"),
    FailsafeRow("geofence", "beyond GF_MAX_HOR_DIST / GF_MAX_VER_DIST from home or outside "
                "the uploaded fence", "GF_ACTION", {2: "hold", 3: "rtl", 5: "land"}),
    FailsafeRow("battery_critical", "battery critical (BAT_CRIT_THR) for COM_BAT_DEB_S",
                "COM_LOW_BAT_ACT", {1: "rtl", 3: "rtl", 2: "land"}),
    FailsafeRow("battery_emergency", "battery emergency (BAT_EMERGEN_THR) for COM_BAT_DEB_S",
                "COM_LOW_BAT_ACT", {1: "rtl", 2: "land", 3: "land"}),
    FailsafeRow("flight_time", "remaining flight time < time to return and land + "
                "COM_FLTT_MARGIN for COM_BAT_DEB_S", "COM_FLTT_LOW_ACT", {3: "rtl"}),
    FailsafeRow("dftc", "DFTC minimum-time indicator above MC_DFTC_TMIN for MC_DFTC_TDEB",
                "MC_DFTC_ABORT", {1: "rtl", 2: "land"}),
    FailsafeRow("fleet", "FLEET guidance older than FLK_LOSS_T, or no position", "", {},
                fixed="hold"),
    FailsafeRow("degraded_yaw", "the attainable set gives up yaw", "CA_DEG_ACT", {1: "land"}),
    FailsafeRow("degraded_hover", "only relaxed hover left, or nothing can hold the vehicle",
                "", {}, fixed="land"),
)


class Decision(NamedTuple):
    """What a failsafe check decided: the event to post (None = none), then the action ('' =
    none) with the reason recorded as ``failsafe``."""

    event: object | None
    action: str = ""
    reason: str = ""


@dataclass(frozen=True, slots=True)
class FailsafeSettings:
    actions: dict[str, str] = field(default_factory=dict)   # row name -> action
    datalink_act: int = 0            # NAV_DLL_ACT (0 disabled: no failsafe and no mention)
    offboard_loss_s: float = 0.0     # COM_OF_LOSS_T
    position_loss_s: float = 0.0     # COM_POS_LOSS_T
    fence_hor_m: float = 0.0         # GF_MAX_HOR_DIST (0 = none)
    fence_ver_m: float = 0.0         # GF_MAX_VER_DIST (0 = none)
    battery_debounce_s: float = 0.0  # COM_BAT_DEB_S
    flight_time_on: bool = False     # COM_FLTT_LOW_ACT != 0
    flight_time_margin_s: float = 0.0
    flight_time_arm_s: float = 0.0
    dftc_tmin_s: float = 0.0
    dftc_debounce_s: float = 0.0
    fleet_loss_s: float = 0.0        # FLK_LOSS_T


class Failsafe(ParamStage):
    """Evaluates the table's conditions; see :data:`FAILSAFE_TABLE`."""

    PARAMS: ClassVar[tuple[str, ...]] = (
        "NAV_DLL_ACT", "COM_OBL_ACT", "COM_OF_LOSS_T", "COM_POS_LOSS_T", "GF_ACTION",
        "GF_MAX_HOR_DIST", "GF_MAX_VER_DIST", "COM_LOW_BAT_ACT", "COM_BAT_DEB_S",
        "COM_FLTT_LOW_ACT", "COM_FLTT_MARGIN", "COM_FLTT_ARM_S", "MC_DFTC_TMIN", "MC_DFTC_TDEB",
        "MC_DFTC_ABORT", "FLK_LOSS_T", "CA_DEG_ACT")

    def __init__(self, params: Mapping[str, float]) -> None:
        self.datalink_lost = False
        self.fence_breached = False
        #: extra fence test (uploaded FENCE items), installed by the MAVLink mission server
        self.fence_check: Callable[[np.ndarray], bool] | None = None
        self.pos_lost_since_us = -1
        self._dftc_since_us = -1       # T_min above MC_DFTC_TMIN since (-1 = not)
        self._dftc_aborted = False     # the DFTC abort fired this flight
        #: the battery level acted on (0 ok .. 3 emergency, only rises while armed), since when
        #: each level has been reported, the flight-time debounce and whether it fired
        self.battery_level = 0
        self._bat_since_us = [-1, -1, -1, -1]
        self._fltt_since_us = -1
        self.fltt_fired = False
        #: the last time needed to return and land (s, set by the commander's
        #: ``time_to_home_s``), for telemetry
        self.time_to_home_estimate_s = float("nan")
        self._tth_us = -(1 << 62)
        self.configure(params)

    def configure(self, params: Mapping[str, float]) -> None:
        p = params
        self.settings = FailsafeSettings(
            actions={row.name: row.action(p) for row in FAILSAFE_TABLE},
            datalink_act=int(p["NAV_DLL_ACT"]), offboard_loss_s=p["COM_OF_LOSS_T"],
            position_loss_s=p["COM_POS_LOSS_T"], fence_hor_m=p["GF_MAX_HOR_DIST"],
            fence_ver_m=p["GF_MAX_VER_DIST"], battery_debounce_s=p["COM_BAT_DEB_S"],
            flight_time_on=int(p["COM_FLTT_LOW_ACT"]) != 0,
            flight_time_margin_s=p["COM_FLTT_MARGIN"], flight_time_arm_s=p["COM_FLTT_ARM_S"],
            dftc_tmin_s=p["MC_DFTC_TMIN"], dftc_debounce_s=p["MC_DFTC_TDEB"],
            fleet_loss_s=p["FLK_LOSS_T"])

    def action(self, row: str) -> str:
        return self.settings.actions[row]

    # ------------------------------------------------------------------ links
    def datalink(self, lost: bool, v: CommanderState) -> Decision | None:
        """GCS heartbeat loss / regain (NAV_DLL_ACT); None when nothing changed."""
        if lost == self.datalink_lost:
            return None
        self.datalink_lost = lost
        if not lost:
            return Decision("Data link regained")
        action = self.action("datalink")
        flying = v.flying()
        text = "Data link lost" + (f": failsafe {ACTION_LABEL[action]}"
                                   if action and flying else "")
        return Decision(text, action if flying else "", "data link lost")

    def offboard_lost(self, now_us: int, rx_us: int) -> Decision | None:
        """Offboard: no setpoint for COM_OF_LOSS_T (COM_OBL_ACT)."""
        if now_us - rx_us > self.settings.offboard_loss_s * 1e6:
            action = self.action("offboard")
            return Decision(f"Failsafe: offboard signal lost, {action}", action, "offboard lost")
        return None

    def fleet_fresh(self, now_us: int, guidance_us: int | None) -> bool:
        """A FLEET guidance not older than FLK_LOSS_T."""
        return guidance_us is not None and now_us - guidance_us <= self.settings.fleet_loss_s * 1e6

    def fleet_lost(self, position_lost: bool) -> Decision:
        why = "no position" if position_lost else "fleet guidance lost"
        return Decision(f"Failsafe: {why}, hold", self.action("fleet"), why)

    def position_timeout(self, now_us: int, v: CommanderState) -> Decision | None:
        """Still without position COM_POS_LOSS_T after the loss, in the air: land."""
        if v.flying() and not v.landing and self.pos_lost_since_us >= 0 \
                and now_us - self.pos_lost_since_us >= self.settings.position_loss_s * 1e6:
            return Decision("GPS lost: landing", self.action("position"), "position lost")
        return None

    def geofence(self, pos_ned_m: np.ndarray, home_ned_m: np.ndarray,
                 v: CommanderState) -> Decision | None:
        """GF_MAX_HOR_DIST / GF_MAX_VER_DIST from home, or the uploaded fence (GF_ACTION)."""
        s = self.settings
        d = pos_ned_m - home_ned_m
        hor, ver = s.fence_hor_m, s.fence_ver_m
        breach = (hor > 0 and math.hypot(d[0], d[1]) > hor) or (ver > 0 and -d[2] > ver)
        if not breach and self.fence_check is not None:     # uploaded fence (MissionServer)
            breach = self.fence_check(pos_ned_m)
        if breach and not self.fence_breached:
            self.fence_breached = True
            action = self.action("geofence")
            text = "Geofence breached" + (f": {ACTION_LABEL[action]}" if action else "")
            return Decision(text, action if v.flying() else "", "geofence")
        if not breach and self.fence_breached:
            self.fence_breached = False
        return None

    # ------------------------------------------------------------------ DFTC
    def dftc(self, now_us: int, min_time_s: float, v: CommanderState) -> Decision | None:
        """DFTC autocommander (Zhu, Lawrence, Fisher, Shtessel, Hodel & Lu, "Direct Fault
        Tolerant RLV Attitude Control - A Singular Perturbation Approach", AIAA GNC 2002):
        abort the task when the minimum-time indicator T_min (s, NaN = none) stays above
        MC_DFTC_TMIN for MC_DFTC_TDEB, so a momentary gust never aborts. MC_DFTC_ABORT: 1
        Return (Land without a valid position), 2 Land, 0 warn only. Once per flight; nothing
        while already landing."""
        s = self.settings
        if not (v.armed and v.landed_state == LandedState.IN_AIR):
            self._dftc_since_us = -1
            if v.landed_state == LandedState.ON_GROUND:
                self._dftc_aborted = False
            return None
        thr = s.dftc_tmin_s
        if not min_time_s > thr:            # NaN: not computed
            self._dftc_since_us = -1
            return None
        if self._dftc_since_us < 0:
            self._dftc_since_us = now_us
        if self._dftc_aborted or now_us - self._dftc_since_us < s.dftc_debounce_s * 1e6:
            return None
        self._dftc_aborted = True
        action = self.action("dftc")
        if v.nav_state == NavState.AUTO_LAND or v.landing:
            action = ""                     # already coming down
        elif action == "rtl" and (v.est is None or not v.est.valid):
            action = "land"
        what = {"": "task at risk", "rtl": "aborting: RTL", "land": "aborting: Land"}[action]
        return Decision(f"DFTC: T_min {min_time_s:.1f} s > {thr:.1f} s, {what}", action, "dftc")

    # ------------------------------------------------------------------ degraded authority
    def degraded(self, mode: str, who: str, flying: bool) -> tuple[str, bool]:
        """The STATUSTEXT of a worse attainable mode and whether to land (CA_DEG_ACT for a
        yaw given up; relaxed hover or nothing left always lands in flight)."""
        if mode == "yaw_free":
            land = flying and self.action("degraded_yaw") == "land"
            return "yaw control given up" + (", landing" if land else ""), land
        land = flying and self.action("degraded_hover") == "land"
        if mode == "relaxed_hover":
            return (f"{who}: yaw control given up, relaxed hover" + (", landing" if land else ""),
                    land)
        return f"{who}: cannot hold" + (", landing" if land else ""), land

    # ------------------------------------------------------------------ battery
    def battery(self, now_us: int, health: object, v: CommanderState,
                time_to_home: Callable[[], float]) -> list[Decision]:
        """Battery failsafes from the monitor's :class:`~ftcstack.topics.BatteryHealth`.

        Levels (``health.warning``: 1 low, 2 critical, 3 emergency): a level counts once it has
        been reported for COM_BAT_DEB_S; the level acted on only rises while armed (disarmed it
        follows the monitor). Each rise is one STATUSTEXT (WARNING for low, CRITICAL above). In
        flight COM_LOW_BAT_ACT decides as PX4's ``Failsafe::fromBatteryWarningActParam``: low
        warns; critical: 0 warn, 1 and 3 Return, 2 Land; emergency: 0 warn, 1 Return, 2 and 3
        Land. A Return already flying is not restarted, a landing not repeated; without a
        valid position a Return becomes a Land. Then the remaining flight time check."""
        flying = v.flying()
        raw = getattr(health, "warning", 0)
        try:
            raw = int(raw)
        except (TypeError, ValueError):
            raw = 0
        raw = 0 if raw < 0 else (3 if raw > 3 else raw)
        deb_us = self.settings.battery_debounce_s * 1e6
        since = self._bat_since_us
        level = 0
        for k in (1, 2, 3):
            if raw >= k:
                if since[k] < 0:
                    since[k] = now_us
                if now_us - since[k] >= deb_us:
                    level = k
            else:
                since[k] = -1
        if not v.armed and level < self.battery_level:
            self.battery_level = level           # on the ground, disarmed: follows the monitor
        out: list[Decision] = []
        if level > self.battery_level:
            self.battery_level = level
            out.append(self._battery_level_action(level, health, flying, v))
        fltt = self._flight_time(now_us, health, flying, v, time_to_home)
        if fltt is not None:
            out.append(fltt)
        return out

    def _battery_level_action(self, level: int, health: object, flying: bool,
                              v: CommanderState) -> Decision:
        """The one STATUSTEXT and the action of a new battery level (see battery)."""
        frac = _as_float(getattr(health, "remaining_frac", None))
        pct = f" ({100.0 * frac:.0f} % left)" if math.isfinite(frac) else ""
        name = LEVEL_NAMES[level]
        action = ""
        if level == 2:
            action = self.action("battery_critical")
        elif level == 3:
            action = self.action("battery_emergency")
        what = ""
        if not flying:
            action = ""
        elif action == "rtl" and (v.nav_state == NavState.AUTO_RTL or v.landing):
            what, action = (": already landing" if v.landing else ": already returning"), ""
        elif action == "land" and v.landing:
            what, action = ": already landing", ""
        elif action == "rtl" and (v.est is None or not v.est.valid or v.position_lost):
            action = "land"                      # no position to return with
        if action:
            what = ": Return" if action == "rtl" else ": Land"
        elif level >= 2 and flying and not what:
            what = ": land as soon as possible"
        sev = SEV_WARNING if level == 1 else SEV_CRITICAL
        return Decision(StatusEvent(f"Battery {name}{pct}{what}", sev), action, f"battery {name}")

    def _flight_time(self, now_us: int, health: object, flying: bool, v: CommanderState,
                     time_to_home: Callable[[], float]) -> Decision | None:
        """Remaining flight time (COM_FLTT_LOW_ACT 1 warn, 3 Return): ``health.remaining_s``
        below the time to return and land + COM_FLTT_MARGIN for COM_BAT_DEB_S, once per
        flight; never while climbing out or in the first COM_FLTT_ARM_S after the takeoff,
        never while returning or landing, and not on a NaN prediction."""
        s = self.settings
        if v.landed_state == LandedState.ON_GROUND:
            self.fltt_fired = False              # a new flight may warn again
        remaining = _as_float(getattr(health, "remaining_s", None))
        climbing_out = v.landed_state != LandedState.IN_AIR
        too_early = v.takeoff_time_us < 0 or \
            now_us - v.takeoff_time_us < s.flight_time_arm_s * 1e6
        returning = v.nav_state == NavState.AUTO_RTL or v.landing
        if not s.flight_time_on or not flying or climbing_out or too_early or returning \
                or self.fltt_fired or not math.isfinite(remaining) or v.est is None:
            self._fltt_since_us = -1
            return None
        # the Return's time changes slowly: recomputed twice a second (~18 us in Python)
        if now_us - self._tth_us >= 500_000 or not math.isfinite(self.time_to_home_estimate_s):
            self._tth_us = now_us
            time_to_home()                       # sets time_to_home_estimate_s
        needed = self.time_to_home_estimate_s
        if not remaining < needed + s.flight_time_margin_s:
            self._fltt_since_us = -1
            return None
        if self._fltt_since_us < 0:
            self._fltt_since_us = now_us
        if now_us - self._fltt_since_us < s.battery_debounce_s * 1e6:
            return None
        self.fltt_fired = True
        ret = self.action("flight_time") == "rtl"
        event = StatusEvent(
            f"Remaining flight time low: {remaining:.0f} s left, {needed:.0f} s to return and "
            f"land + {s.flight_time_margin_s:.0f} s reserve" + (": Return" if ret else ""),
            SEV_CRITICAL)
        if not ret:
            return Decision(event)
        valid = v.est.valid and not v.position_lost
        return Decision(event, "rtl" if valid else "land", "flight time low")


def _as_float(x: object) -> float:
    """``float(x)``, NaN for None or anything that is not a number."""
    try:
        return float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return float("nan")
