"""The scenario pilot: drives the commander through the plan steps in lockstep."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ftcstack.commander import MissionItem
from ftcstack.harness.scenario.schema import LOOP_STEPS, PlanStep
from ftcstack.harness.sitl import SitlVehicle
from ftcstack.topics import LandedState, NavState


@dataclass
class StepRecord:
    """What became of one plan step (simulated seconds)."""

    index: int
    do: str
    t_start_s: float
    t_end_s: float = math.nan
    ok: bool = False
    note: str = ""


class PlanPilot:
    """Drives the commander through the plan, one step after the other, in lockstep (like
    :class:`ftcstack.harness.sitl.ScriptedPilot`). ``on_hover(t)`` is called when the takeoff ends.

    ``circle`` and ``patrol`` fly laps as missions of straight legs (a lap per mission, started
    again when it is finished, or ``laps`` laps in one). ``until: cutoff`` ends the step at the
    first tick the plant's TRUE terminal voltage under load is below the cut-off cells x
    cell_v_empty (``BAT1_V_EMPTY`` when set: the cut-off the monitor is told), ``t_cutoff_s``;
    this harness reads the truth, the stack never does. ``until: failsafe`` ends it when the
    commander has left the mission on its own (Return / Land: ``left_plan``) and the vehicle
    has landed and disarmed. A vehicle that leaves a ``laps`` step that way fails the step (the
    pilot does not interfere with the commander's Return)."""

    SETTLED_M_S = 0.3
    GOTO_ACCEPT_M = 0.5
    CUTOFF_EVERY = 5          # ticks between checks of the true voltage (until: cutoff), 50 Hz at 250 Hz

    def __init__(self, steps: tuple[PlanStep, ...], on_hover=None) -> None:  # noqa: ANN001
        self.steps = steps
        self.on_hover = on_hover
        self.index = 0
        self.started = False
        self.records: list[StepRecord] = []
        self.failure = ""
        self.completed = False
        self.t_hover_s = math.nan
        self._target = np.zeros(3)
        #: the instant the true loaded terminal voltage reached the cut-off (until: cutoff)
        self.t_cutoff_s = math.nan
        #: (time s, nav state name) when the commander left a circle / patrol mission
        self.left_plan: tuple[float, str] | None = None
        self.laps_done = 0
        self._lap_items: list[MissionItem] = []
        self._v_cut = math.nan

    @property
    def finished(self) -> bool:
        return self.completed or bool(self.failure)

    def step_at(self, t_s: float) -> StepRecord | None:
        for r in self.records:
            if r.t_start_s <= t_s and (not math.isfinite(r.t_end_s) or t_s < r.t_end_s):
                return r
        return None

    def _fail(self, sim: SitlVehicle, why: str) -> None:
        rec = self.records[-1] if self.records else None
        if rec is not None and not math.isfinite(rec.t_end_s):
            rec.t_end_s, rec.note = sim.t_s, why
        self.failure = why
        cmd = sim.autopilot.commander
        if cmd.armed and cmd.landed_state != LandedState.ON_GROUND and cmd.nav_state != NavState.AUTO_LAND:
            cmd.land()

    def __call__(self, sim: SitlVehicle) -> None:
        if self.finished:
            return
        cmd = sim.autopilot.commander
        est = sim.autopilot.estimate
        t = sim.t_s
        step = self.steps[self.index]
        if not self.started:
            if step.do == "takeoff":
                if not (sim.autopilot.status.prearm_ok and t > 1.0):
                    if t > 60.0:
                        self._fail(sim, f"step 0 (takeoff): not ready to arm ({sim.autopilot.status.prearm_reason})")
                    return
                ok, why = cmd.arm()
                if ok:
                    ok, why = cmd.takeoff(float(step.altitude_m))
            elif not cmd.armed and step.do not in ("land", "wait_landed"):
                ok, why = False, "vehicle not flying"
            else:
                ok, why = self._start(step, sim, est)
            self.records.append(StepRecord(self.index, step.do, t))
            self.started = True
            if not ok:
                self._fail(sim, f"step {self.index} ({step.do}): {why}")
                return
        rec = self.records[-1]
        elapsed = t - rec.t_start_s
        if step.do in LOOP_STEPS:
            verdict = self._loop(step, sim, t)
            if verdict:                              # left a laps step: failed, no interference
                rec.t_end_s, rec.note = t, verdict
                self.failure = f"step {self.index} ({step.do}): {verdict}"
                return
            done = verdict == ""
        else:
            done = self._done(step, sim, est, elapsed)
        if done:
            rec.t_end_s, rec.ok = t, True
            if step.do == "takeoff":
                self.t_hover_s = t
                if self.on_hover is not None:
                    self.on_hover(t)
            self.index += 1
            self.started = False
            if self.index == len(self.steps):
                self.completed = True
            return
        if not cmd.armed and step.do not in ("land", "wait_landed") and elapsed > 0.5 \
                and not (step.do in LOOP_STEPS and self.left_plan is not None):
            self._fail(sim, f"step {self.index} ({step.do}): the vehicle landed and disarmed")
            return
        timeout = step.timeout_s if step.timeout_s is not None else step.default_timeout_s()
        if elapsed > timeout:
            self._fail(sim, f"step {self.index} ({step.do}): timed out after {timeout:g} s")

    def _start(self, step: PlanStep, sim: SitlVehicle, est) -> tuple[bool, str]:  # noqa: ANN001
        cmd = sim.autopilot.commander
        if step.do == "hold":
            return True, ""
        if step.do == "land":
            return cmd.land() if cmd.armed else (True, "")
        if step.do == "wait_landed":
            return True, ""
        if est is None:
            return False, "no estimate"
        p = est.pos_ned_m
        if step.do == "square":
            s = float(step.side_m)
            speed = float(step.speed_m_s or 2.0)
            corners = [(s, 0.0), (s, s), (0.0, s), (0.0, 0.0)]
            cmd.set_mission([MissionItem((p[0] + n, p[1] + e, p[2]), speed_m_s=speed) for n, e in corners])
            return cmd.start_mission()
        if step.do in LOOP_STEPS:
            return self._start_loop(step, sim, p)
        if step.do == "goto":
            n, e = step.ne_m
            d = -float(step.altitude_m) if step.altitude_m is not None else math.nan
            self._target = np.array([n, e, d if math.isfinite(d) else p[2]])
            return cmd.goto(np.array([n, e, d]), speed_m_s=float(step.speed_m_s or math.nan))
        return False, f"unknown step {step.do!r}"

    def _start_loop(self, step: PlanStep, sim: SitlVehicle, p: np.ndarray) -> tuple[bool, str]:
        """Build one lap of a circle / patrol from the present position ``p`` and start it."""
        cmd = sim.autopilot.commander
        speed = float(step.speed_m_s or math.nan)
        d = -float(step.altitude_m) if step.altitude_m is not None else float(p[2])
        self.laps_done = 0
        self.left_plan = None
        b = sim.airframe.battery
        v_empty = float(sim.params["BAT1_V_EMPTY"]) if "BAT1_V_EMPTY" in sim.params else -1.0
        self._v_cut = b.cells * (v_empty if v_empty > 0 else b.cell_v_empty)
        if step.do == "circle":
            # PX4's Orbit (the commander's MAV_CMD_DO_ORBIT): a smooth circle at a constant
            # speed, clockwise seen from above, entered at its nearest point
            r = float(step.radius_m)
            cn, ce = (tuple(step.centre_ne_m) if step.centre_ne_m is not None
                      else (float(p[0]) + r, float(p[1])))
            speed = speed if math.isfinite(speed) else float(sim.params["MPC_XY_CRUISE"])
            return cmd.orbit(np.array([cn, ce, d]), r, speed)
        # patrol: a square from the south-west corner: north, east, south, west (clockwise)
        h = 0.5 * float(step.side_m)
        cn, ce = (tuple(step.centre_ne_m) if step.centre_ne_m is not None
                  else (float(cmd.home_ned_m[0]), float(cmd.home_ned_m[1])))
        pts = [(cn + h, ce - h), (cn + h, ce + h), (cn - h, ce + h), (cn - h, ce - h)]
        far = math.hypot(float(p[0]) - pts[-1][0], float(p[1]) - pts[-1][1]) > 1.0
        entry = [pts[-1]] if far else []
        self._lap_items = [MissionItem((n, e, d), speed_m_s=speed) for n, e in pts]
        laps = step.laps if step.laps is not None else 1
        items = [MissionItem((n, e, d), speed_m_s=speed) for n, e in entry] + self._lap_items * laps
        cmd.set_mission(items)
        return cmd.start_mission()

    def _loop(self, step: PlanStep, sim: SitlVehicle, t: float) -> str | None:
        """A circle / patrol tick: None = go on, "" = the step is done, else why it failed."""
        cmd = sim.autopilot.commander
        if self.left_plan is None:
            # the truth at 50 Hz (the log's rate; PlantTruth costs ~50 us to build)
            if step.until == "cutoff" and sim.ticks % self.CUTOFF_EVERY == 0 \
                    and sim.plant.truth().battery_voltage_v < self._v_cut:
                self.t_cutoff_s = t
                return ""
            if step.do == "circle":
                if cmd.nav_state != NavState.ORBIT:
                    self.left_plan = (t, cmd.nav_state.name)
                    return None if step.until == "failsafe" else \
                        f"the commander left the plan ({cmd.nav_state.name})"
                o = cmd._orbit
                self.laps_done = int(o.laps) if o is not None else self.laps_done
                return "" if step.laps is not None and self.laps_done >= step.laps else None
            lap_over = cmd.mission_finished and cmd.nav_state == NavState.AUTO_LOITER
            if cmd.nav_state != NavState.AUTO_MISSION and not lap_over:
                self.left_plan = (t, cmd.nav_state.name)
                if step.until != "failsafe":
                    return f"the commander left the plan ({cmd.nav_state.name})"
                return None
            if lap_over:
                self.laps_done += step.laps if step.laps is not None else 1
                if step.laps is not None:
                    return ""
                cmd.set_mission(list(self._lap_items))               # until: another lap
                ok, why = cmd.start_mission()
                if not ok:
                    return f"lap {self.laps_done + 1} not started: {why}"
            return None
        # until: failsafe, the commander is bringing it down: done once landed and disarmed
        return "" if not cmd.armed else None

    def _done(self, step: PlanStep, sim: SitlVehicle, est, elapsed: float) -> bool:  # noqa: ANN001
        cmd = sim.autopilot.commander
        settled = est is not None and float(np.linalg.norm(est.vel_ned_m_s)) < self.SETTLED_M_S
        if step.do == "takeoff":
            return cmd.landed_state == LandedState.IN_AIR and cmd.nav_state == NavState.AUTO_LOITER
        if step.do == "hold":
            return elapsed >= float(step.duration_s)
        if step.do == "square":
            return cmd.mission_finished and settled
        if step.do == "goto":
            return est is not None and settled and \
                float(np.linalg.norm(est.pos_ned_m - self._target)) < self.GOTO_ACCEPT_M
        return not cmd.armed            # land, wait_landed
