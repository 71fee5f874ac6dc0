"""Multirotor cascade (ftcstack.control): unit tests and closed-loop tests on a rigid body.

The closed-loop model lives here (the stack never imports vehicles/): a point mass plus a rigid
body attitude, integrated at 500 Hz (semi-implicit Euler, exponential-map attitude update), with
the true mass +10 % and inertia +15 % from the airframe's nominal values; the torques and thrust
are the VirtualCommand itself (no mixer), optionally through a first-order motor lag; the
controllers run at the IMU rate (250 Hz) on perfect state knowledge.
"""

from __future__ import annotations

import ast
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from ftcstack.config import AirframeConfig, load_airframe
from ftcstack.control import (
    AttitudeController,
    DerivativeFilter,
    Pid,
    PositionController,
    RateController,
    estimate_thrust_max_n,
)
from ftcstack import frames as quat
from ftcstack.topics import (
    AllocatorStatus,
    AttitudeSetpoint,
    RateSetpoint,
    StateEstimate,
    TrajectorySetpoint,
)

G = 9.80665
NAN = math.nan
CTRL_HZ = 250
PHYS_SUBSTEPS = 2          # 500 Hz physics
MASS_ERR = 1.10
INERTIA_ERR = 1.15


@pytest.fixture(scope="module")
def airframe() -> AirframeConfig:
    return load_airframe("octo_x8_coax")


def with_gains(af: AirframeConfig, **changes) -> AirframeConfig:
    return dataclasses.replace(af, gains=dataclasses.replace(af.gains, **changes))


# --------------------------------------------------------------------------- test plant


class RigidBody:
    """Point mass + rigid-body attitude, NED/FRD, torques and thrust applied directly.

    J w' = M - w x J w;  q <- q exp(w dt);  m a = m g e_z + R(q) (0, 0, -T)."""

    def __init__(self, mass: float, inertia: tuple[float, float, float],
                 pos=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0), lag_s: float = 0.0) -> None:
        self.m = mass
        self.jx, self.jy, self.jz = inertia
        self.p = list(pos)
        self.v = [0.0, 0.0, 0.0]
        self.a = [0.0, 0.0, 0.0]
        self.q = tuple(q)
        self.w = [0.0, 0.0, 0.0]
        self.lag_s = lag_s
        self.u = [0.0, 0.0, 0.0, mass * G]   # actuator state (start in hover)

    def step(self, v: np.ndarray, dt: float) -> None:
        cmd = v.tolist()
        if self.lag_s > 0.0:
            k = dt / (self.lag_s + dt)
            self.u = [u + k * (c - u) for u, c in zip(self.u, cmd)]
        else:
            self.u = cmd
        mx, my, mz, thrust = self.u
        jx, jy, jz = self.jx, self.jy, self.jz
        wx, wy, wz = self.w
        hx, hy, hz = jx * wx, jy * wy, jz * wz
        wx += dt * (mx - (wy * hz - wz * hy)) / jx
        wy += dt * (my - (wz * hx - wx * hz)) / jy
        wz += dt * (mz - (wx * hy - wy * hx)) / jz
        self.w = [wx, wy, wz]
        self.q = quat.normalize(quat.mul(self.q, quat.from_rotvec(wx * dt, wy * dt, wz * dt)))
        fx, fy, fz = quat.rotate(self.q, (0.0, 0.0, -thrust / self.m))
        self.a = [fx, fy, fz + G]
        for i in range(3):
            self.v[i] += self.a[i] * dt
            self.p[i] += self.v[i] * dt

    def estimate(self, t_us: int) -> StateEstimate:
        z = np.zeros(3)
        return StateEstimate(t_us, np.array(self.q), np.array(self.w), np.array(self.p),
                             np.array(self.v), np.array(self.a), z, z, z, z, z,
                             np.array(quat.to_euler(self.q)), True)


class Sim:
    """The three stages around a perturbed RigidBody."""

    def __init__(self, af: AirframeConfig, pos=(0.0, 0.0, -10.0), q=(1.0, 0.0, 0.0, 0.0),
                 lag_s: float = 0.0) -> None:
        self.af = af
        self.pos_ctl = PositionController.from_config(af)
        self.att_ctl = AttitudeController.from_config(af)
        self.rate_ctl = RateController.from_config(af)
        self.body = RigidBody(af.mass_kg * MASS_ERR,
                              tuple(j * INERTIA_ERR for j in af.inertia_kg_m2), pos, q, lag_s)
        self.k = 0

    def run(self, duration_s: float, sp_fn, level: str = "pos", limits=None) -> dict[str, np.ndarray]:
        """Fly ``sp_fn(t) -> setpoint`` for ``duration_s``; ``level`` = which stage the setpoint
        enters ('pos', 'att', 'rate'). Returns logged arrays."""
        b = self.body
        dt = 1.0 / CTRL_HZ
        log = {k: [] for k in ("t", "pos", "vel", "euler", "tilt", "rate", "tilt_sp", "thrust")}
        for _ in range(int(round(duration_s * CTRL_HZ))):
            t = self.k * dt
            t_us = self.k * 1_000_000 // CTRL_HZ
            est = b.estimate(t_us)
            sp = sp_fn(t)
            if level == "pos":
                att_sp = self.pos_ctl.step(t_us, est, sp, limits)
            else:
                att_sp = sp
            if level in ("pos", "att"):
                rate_sp = self.att_ctl.step(t_us, est, att_sp)
                log["tilt_sp"].append(quat.tilt_of(att_sp.q_frd_to_ned.tolist()))
            else:
                rate_sp = sp
            cmd = self.rate_ctl.step(t_us, est, rate_sp, limits)
            log["thrust"].append(cmd.v[3])
            for _ in range(PHYS_SUBSTEPS):
                b.step(cmd.v, dt / PHYS_SUBSTEPS)
            self.k += 1
            log["t"].append(self.k * dt)
            log["pos"].append(list(b.p))
            log["vel"].append(list(b.v))
            log["euler"].append(quat.to_euler(b.q))
            log["tilt"].append(quat.tilt_of(b.q))
            log["rate"].append(list(b.w))
        return {k: np.array(v) for k, v in log.items()}


def traj(pos=(0.0, 0.0, -10.0), vel=(NAN, NAN, NAN), acc=(NAN, NAN, NAN), yaw=0.0,
         yaw_rate=NAN) -> TrajectorySetpoint:
    return TrajectorySetpoint(0, np.array(pos, float), np.array(vel, float), np.array(acc, float),
                              yaw, yaw_rate)


def status(limit_pos=(False,) * 4, limit_neg=(False,) * 4) -> AllocatorStatus:
    z4 = np.zeros(4)
    return AllocatorStatus(0, z4, z4, np.zeros(8, bool), np.zeros(8, bool),
                           np.array(limit_pos, bool), np.array(limit_neg, bool), True, 0)


def settle_time(t: np.ndarray, x: np.ndarray, ref: float, band: float) -> float:
    """Time after which |x - ref| stays within band (0 if always)."""
    out = np.nonzero(np.abs(x - ref) > band)[0]
    return float(t[out[-1]]) if len(out) else 0.0


def smooth_move(t: float, dist: float = 10.0, v_max: float = 2.0, a_max: float = 2.0):
    """Jerk-limited 1-D move (cosine-shaped acceleration pulses): returns (pos, vel, acc)."""
    ta = 2.0 * v_max / a_max           # duration of one acceleration pulse (mean accel a_max/2)
    d_acc = 0.5 * v_max * ta
    tc = (dist - 2.0 * d_acc) / v_max
    total = 2.0 * ta + tc

    def pulse(s):  # acceleration a_max/2 (1 - cos(2 pi s/ta)) integrated
        w = 2.0 * math.pi / ta
        a = 0.5 * a_max * (1.0 - math.cos(w * s))
        v = 0.5 * a_max * (s - math.sin(w * s) / w)
        x = 0.5 * a_max * (0.5 * s * s - (1.0 - math.cos(w * s)) / (w * w))
        return x, v, a

    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t < ta:
        return pulse(t)
    if t < ta + tc:
        return d_acc + v_max * (t - ta), v_max, 0.0
    if t < total:
        x, v, a = pulse(total - t)
        return dist - x, v, -a
    return dist, 0.0, 0.0


# --------------------------------------------------------------------------- helpers


def test_quat_dcm_round_trip_and_rotation():
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = quat.canonical(quat.normalize(tuple(rng.normal(size=4))))
        r = quat.to_dcm(q)
        assert np.allclose(quat.from_dcm(r), q, atol=1e-12)
        v = tuple(rng.normal(size=3))
        assert np.allclose(quat.rotate(q, v), np.array(r) @ np.array(v), atol=1e-12)
        assert np.allclose(quat.rotate_inv(q, quat.rotate(q, v)), v, atol=1e-12)
        assert np.allclose(quat.dcm_z(q), np.array(r)[:, 2], atol=1e-12)
        assert np.allclose(quat.ned_z_in_body(q), np.array(r)[2, :], atol=1e-12)
        e = quat.to_euler(q)
        assert np.allclose(quat.canonical(quat.from_euler(*e)), q, atol=1e-9)


def test_quat_two_vectors_and_body_z_yaw():
    rng = np.random.default_rng(2)
    for _ in range(50):
        a = rng.normal(size=3)
        b = rng.normal(size=3)
        q = quat.from_two_vectors(tuple(a), tuple(b))
        assert np.allclose(quat.rotate(q, tuple(a / np.linalg.norm(a))), b / np.linalg.norm(b), atol=1e-9)
        b[2] = abs(b[2]) + 0.1                    # upright-ish thrust direction
        yaw = rng.uniform(-math.pi, math.pi)
        q = quat.from_body_z_and_yaw(*(3.0 * b), yaw)
        assert np.allclose(quat.dcm_z(q), b / np.linalg.norm(b), atol=1e-9)
        assert abs(quat.wrap_pi(quat.yaw_of(q) - yaw)) < 1e-9
    q = quat.from_two_vectors((0.0, 0.0, 1.0), (0.0, 0.0, -1.0))   # 180 deg
    assert np.allclose(quat.rotate(q, (0.0, 0.0, 1.0)), (0.0, 0.0, -1.0), atol=1e-12)


def test_pid_clamp_and_conditional_integration():
    pid = Pid(2.0, 10.0, 0.5, i_limit=1.0)
    assert pid.step(0.3, 4.0, 0.01) == pytest.approx(2.0 * 0.3 - 0.5 * 4.0)   # I used before update
    assert pid.integral == pytest.approx(0.03)
    for _ in range(1000):
        pid.integrate(1.0, 0.01)
    assert pid.integral == pytest.approx(1.0)          # clamped
    pid.integrate(-1.0, 0.01, block_neg=True)
    assert pid.integral == pytest.approx(1.0)          # blocked downwards
    pid.integrate(-1.0, 0.01, block_pos=True)
    assert pid.integral == pytest.approx(0.9)          # unwinding allowed
    with pytest.raises(ValueError):
        Pid(-1.0)


def test_derivative_filter_converges_to_slope():
    f = DerivativeFilter(30.0)
    assert f.update(1.0, 0.004) == 0.0                 # first sample only initialises
    for k in range(1, 200):
        d = f.update(1.0 + 3.0 * k * 0.004, 0.004)
    assert d == pytest.approx(3.0, rel=1e-6)
    assert f.update(5.0, 0.0) == d                     # dt = 0: unchanged


def test_stages_do_not_import_vehicles():
    root = Path(__file__).resolve().parents[2] / "ftcstack" / "control"
    for path in root.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            assert not any(n == "vehicles" or n.startswith("vehicles.") for n in names), path


def test_thrust_ceiling_estimate_is_plausible(airframe):
    t_max = estimate_thrust_max_n(airframe)
    weight = airframe.mass_kg * G
    assert 1.5 < t_max / weight < 3.5


# --------------------------------------------------------------------------- rate loop


def test_rate_output_is_inertia_times_command_plus_gyroscopic(airframe):
    rc = RateController.from_config(airframe)
    w = np.array([0.7, -1.3, 2.1])
    est = RigidBody(1.0, (1.0, 1.0, 1.0)).estimate(0)
    est = dataclasses.replace(est, rate_frd_rad_s=w)
    err = np.array([0.2, -0.1, 0.05])
    v = rc.step(0, est, RateSetpoint(0, w + err, 25.0)).v
    j = np.array(airframe.inertia_kg_m2)
    gains = np.array([airframe.gains.rate_roll.p, airframe.gains.rate_pitch.p, airframe.gains.rate_yaw.p])
    expected = j * gains * err + np.cross(w, j * w)
    assert np.allclose(v[:3], expected, rtol=1e-12, atol=1e-12)
    assert v[3] == 25.0


@pytest.mark.parametrize("axis", [0, 1])
def test_rate_step_settles(airframe, axis):
    sim = Sim(airframe)
    sp_rate = np.zeros(3)
    sp_rate[axis] = 1.0
    log = sim.run(0.6, lambda t: RateSetpoint(0, sp_rate, airframe.mass_kg * G), level="rate")
    w = log["rate"][:, axis]
    assert settle_time(log["t"], w, 1.0, 0.05) < 0.3
    assert w.max() < 1.10                                 # no big overshoot
    assert np.abs(log["rate"][:, [i for i in range(3) if i != axis]]).max() < 0.02


def test_rate_step_with_motor_lag_stays_well_damped(airframe):
    """Same step through a 55 ms first-order motor lag (the octo's 50 ms + 10 %)."""
    sim = Sim(airframe, lag_s=0.055)
    log = sim.run(0.8, lambda t: RateSetpoint(0, np.array([1.0, 0.0, 0.0]), 27.0), level="rate")
    w = log["rate"][:, 0]
    assert w.max() < 1.15
    assert settle_time(log["t"], w, 1.0, 0.05) < 0.4


# --------------------------------------------------------------------------- attitude loop


def test_attitude_roll_step_settles(airframe):
    sim = Sim(airframe)
    q_sp = np.array(quat.from_euler(math.radians(20.0), 0.0, 0.0))
    log = sim.run(1.5, lambda t: AttitudeSetpoint(0, q_sp, 0.0, 30.0), level="att")
    roll = np.degrees(log["euler"][:, 0])
    assert settle_time(log["t"], roll, 20.0, 1.0) < 0.8
    assert roll.max() < 22.0
    assert abs(roll[-1] - 20.0) < 0.3
    assert np.abs(np.degrees(log["euler"][:, 1:])).max() < 0.5


def test_attitude_yaw_step_settles_level(airframe):
    sim = Sim(airframe)
    q_sp = np.array(quat.from_euler(0.0, 0.0, math.radians(90.0)))
    log = sim.run(3.0, lambda t: AttitudeSetpoint(0, q_sp, 0.0, 30.0), level="att")
    yaw = np.degrees(log["euler"][:, 2])
    assert settle_time(log["t"], yaw, 90.0, 1.0) < 2.5
    assert yaw.max() < 93.0
    assert np.degrees(log["tilt"]).max() < 1.0           # yawing does not tilt the vehicle
    assert np.abs(log["rate"][:, 2]).max() <= math.radians(airframe.gains.max_rate_deg_s[2]) * 1.05


def test_attitude_prioritises_tilt_over_yaw(airframe):
    """Combined 30 deg roll + 120 deg yaw step: the thrust direction converges first."""
    sim = Sim(airframe)
    q_sp = quat.from_euler(math.radians(30.0), 0.0, math.radians(120.0))
    sim.run(0.5, lambda t: AttitudeSetpoint(0, np.array(q_sp), 0.0, 30.0), level="att")
    z, z_sp = quat.dcm_z(sim.body.q), quat.dcm_z(q_sp)
    thrust_axis_err = math.degrees(math.acos(min(1.0, sum(a * b for a, b in zip(z, z_sp)))))
    yaw_err = abs(math.degrees(quat.wrap_pi(quat.yaw_of(sim.body.q) - math.radians(120.0))))
    assert thrust_axis_err < 0.1 * 30.0        # thrust direction nearly there...
    assert yaw_err > 0.25 * 120.0              # ...while yaw is still turning
    sim.run(1.5, lambda t: AttitudeSetpoint(0, np.array(q_sp), 0.0, 30.0), level="att")
    assert abs(math.degrees(quat.wrap_pi(quat.yaw_of(sim.body.q) - math.radians(120.0)))) < 1.0
    rc = AttitudeController.from_config(airframe)
    assert rc.yaw_w == pytest.approx(airframe.gains.att_p[2] / airframe.gains.att_p[0])


def test_attitude_rate_limits(airframe):
    ac = AttitudeController.from_config(airframe)
    est = RigidBody(1.0, (1.0, 1.0, 1.0)).estimate(0)
    sp = AttitudeSetpoint(0, np.array(quat.from_euler(math.radians(80.0), 0.0, math.radians(170.0))),
                          0.0, 20.0)
    r = ac.step(0, est, sp).rate_frd_rad_s
    lim = np.radians(airframe.gains.max_rate_deg_s)
    assert np.all(np.abs(r) <= lim + 1e-12)
    assert np.max(np.abs(r) / lim) == pytest.approx(1.0)          # a large error hits a limit
    sp0 = AttitudeSetpoint(0, np.array([1.0, 0.0, 0.0, 0.0]), 0.5, 20.0)   # yaw-rate feed-forward
    assert np.allclose(ac.step(0, est, sp0).rate_frd_rad_s, [0.0, 0.0, 0.5])


# --------------------------------------------------------------------------- position loop


def test_hover_hold_absorbs_mass_error(airframe):
    sim = Sim(airframe)
    log = sim.run(10.0, lambda t: traj())
    z_err = log["pos"][:, 2] + 10.0
    after = log["t"] > 5.0
    assert np.abs(z_err[after]).max() < 0.05
    assert np.abs(log["pos"][:, :2]).max() < 0.01
    # the z integrator has learnt the hover thrust of the heavier plant: T = m_true g
    assert sim.pos_ctl.vel_integral_ned[2] == pytest.approx(G * (1.0 - MASS_ERR), rel=0.05)
    assert log["thrust"][-1] == pytest.approx(airframe.mass_kg * MASS_ERR * G, rel=0.01)


def test_hover_without_integrator_sags(airframe):
    """Control experiment for the test above: with vel_z.i = 0 the 10 % mass error is not
    absorbed and the vehicle settles visibly low."""
    af = with_gains(airframe, vel_z=dataclasses.replace(airframe.gains.vel_z, i=0.0))
    log = Sim(af).run(6.0, lambda t: traj())
    assert log["pos"][-1, 2] + 10.0 > 0.15


def test_ten_metre_move_at_two_m_s(airframe):
    sim = Sim(airframe)
    sim.run(5.0, lambda t: traj())                  # settle the hover first

    def sp(t):
        x, v, a = smooth_move(t - 5.0)
        return traj((x, 0.0, -10.0), (v, 0.0, 0.0), (a, 0.0, 0.0))

    log = sim.run(10.0, sp)
    t = log["t"]
    ref = np.array([smooth_move(tt - 5.0)[0] for tt in t])
    x = log["pos"][:, 0]
    assert np.abs(x - ref).max() < 0.25
    assert log["vel"][:, 0].max() < 2.25
    assert np.abs(log["pos"][:, 2] + 10.0).max() < 0.05
    cruise = (t > 7.5) & (t < 10.0)
    assert np.abs(log["vel"][cruise, 0] - 2.0).max() < 0.1
    assert abs(x[-1] - 10.0) < 0.05
    assert np.degrees(log["tilt"]).max() < airframe.gains.max_tilt_deg


def test_tilt_limit_respected_with_vertical_priority(airframe):
    af = with_gains(airframe, max_tilt_deg=20.0, max_accel_xy_m_s2=20.0, max_vel_xy_m_s=15.0)
    sim = Sim(af)
    sim.run(5.0, lambda t: traj())
    log = sim.run(4.0, lambda t: traj((40.0, 0.0, -10.0)))
    assert sim.pos_ctl.max_tilt_rad == pytest.approx(math.radians(20.0))
    assert np.degrees(log["tilt_sp"]).max() == pytest.approx(20.0, abs=1e-6)   # limit reached...
    assert np.degrees(log["tilt_sp"]).max() <= 20.0 + 1e-6                     # ...never exceeded
    assert np.degrees(log["tilt"]).max() < 21.5
    assert np.abs(log["pos"][:, 2] + 10.0).max() < 0.2   # vertical thrust kept first
    assert log["vel"][:, 0].max() > 5.0


def test_velocity_limits(airframe):
    pc = PositionController.from_config(airframe)
    est = RigidBody(1.0, (1.0, 1.0, 1.0), pos=(0.0, 0.0, -10.0)).estimate(0)
    g = airframe.gains
    pc.step(0, est, traj((300.0, 400.0, -100.0), (5.0, 0.0, 0.0)))
    vx, vy, vz = pc.vel_sp_ned
    assert math.hypot(vx, vy) == pytest.approx(g.max_vel_xy_m_s)
    assert vz == pytest.approx(-g.max_vel_up_m_s)
    pc.step(4000, est, traj((0.0, 0.0, 50.0)))
    assert pc.vel_sp_ned[2] == pytest.approx(g.max_vel_down_m_s)
    # the position correction has priority over the feed-forward (PX4 constrainXY)
    kp = g.pos_p[1]
    pc.step(8000, est, traj((0.0, 10.0, -10.0), (10.0, 0.0, NAN)))   # |corr + ff| > max
    vx, vy, _ = pc.vel_sp_ned
    assert vy == pytest.approx(kp * 10.0)                             # correction kept whole
    assert math.hypot(vx, vy) == pytest.approx(g.max_vel_xy_m_s)      # ff cut to fit
    pc.step(12000, est, traj((0.0, 20.0, -10.0), (10.0, 0.0, NAN)))   # |corr| alone > max
    assert pc.vel_sp_ned[:2] == pytest.approx((0.0, g.max_vel_xy_m_s))


def test_nan_position_flies_velocity(airframe):
    sim = Sim(airframe)
    sim.run(4.0, lambda t: traj())
    log = sim.run(6.0, lambda t: traj((NAN, NAN, -10.0), (1.5, -1.0, NAN)))
    late = log["t"] > 7.0
    assert np.abs(log["vel"][late, 0] - 1.5).max() < 0.05
    assert np.abs(log["vel"][late, 1] + 1.0).max() < 0.05
    assert np.abs(log["pos"][:, 2] + 10.0).max() < 0.1
    assert log["pos"][-1, 0] > 6.0


def test_nan_yaw_holds_heading(airframe):
    yaw0 = math.radians(40.0)
    sim = Sim(airframe, q=quat.from_euler(0.0, 0.0, yaw0))
    log = sim.run(6.0, lambda t: traj((NAN, NAN, -10.0), (2.0, 1.0, NAN), yaw=NAN))
    yaw_dev = np.degrees(np.abs(log["euler"][:, 2] - yaw0))
    assert yaw_dev.max() < 1.5                 # transient while tilting into the move
    assert yaw_dev[-1] < 0.1
    assert np.linalg.norm(log["vel"][-1, :2] - (2.0, 1.0)) < 0.05
    # a finite yaw, then NaN again: the heading at the first NaN tick is latched
    sim.run(3.0, lambda t: traj(yaw=math.radians(-60.0)))
    yaw_now = quat.yaw_of(sim.body.q)
    log = sim.run(4.0, lambda t: traj(yaw=NAN))
    assert np.degrees(np.abs(log["euler"][:, 2] - yaw_now)).max() < 0.5
    # NaN yaw with a yaw rate turns the held heading at that rate
    log = sim.run(2.0, lambda t: traj(yaw=NAN, yaw_rate=0.3))
    turned = quat.wrap_pi(log["euler"][-1, 2] - yaw_now)
    assert turned == pytest.approx(0.6, abs=0.05)


# --------------------------------------------------------------------------- anti-windup


def test_rate_integrator_respects_allocator_limits(airframe):
    est = RigidBody(1.0, (1.0, 1.0, 1.0)).estimate(0)
    sp = RateSetpoint(0, np.array([0.5, -0.5, 0.5]), 20.0)
    free = RateController.from_config(airframe)
    held = RateController.from_config(airframe)
    # roll limited upwards, pitch limited downwards, yaw limited downwards (wrong direction)
    lim = status(limit_pos=(True, False, False, False), limit_neg=(False, True, True, False))
    for k in range(100):
        free.step(k * 4000, est, sp, status())
        held.step(k * 4000, est, sp, lim)
    i_free, i_held = free.integral, held.integral
    assert i_free[0] > 0.5 and i_free[1] < -0.5 and i_free[2] > 0.5
    assert i_held[0] == 0.0 and i_held[1] == 0.0          # frozen in the limited direction
    assert i_held[2] == pytest.approx(i_free[2])          # limit the other way: still integrates
    # a limited axis may still unwind
    back = RateSetpoint(0, np.array([-0.5, 0.0, 0.0]), 20.0)
    for k in range(100, 110):
        free.step(k * 4000, est, back, lim)
    assert free.integral[0] < i_free[0]
    # the clamp
    for k in range(110, 5000):
        free.step(k * 4000, est, sp, status())
    assert free.integral[0] == pytest.approx(airframe.gains.rate_roll.i_limit)


def test_thrust_integrator_respects_allocator_limit(airframe):
    """Vehicle 1 m below its setpoint wants more thrust: with limit_positive[3] (the mixer could
    not give the demanded thrust) I_z must not grow towards more thrust."""
    est = RigidBody(1.0, (1.0, 1.0, 1.0), pos=(0.0, 0.0, -9.0)).estimate(0)
    sp = traj((0.0, 0.0, -10.0))
    free = PositionController.from_config(airframe)
    held = PositionController.from_config(airframe)
    for k in range(200):
        a_free = free.step(k * 4000, est, sp, status())
        a_held = held.step(k * 4000, est, sp, status(limit_pos=(False, False, False, True)))
    assert free.vel_integral_ned[2] < -0.5          # I_z < 0 = more upward thrust
    assert held.vel_integral_ned[2] == 0.0
    assert a_free.thrust_n > a_held.thrust_n
    # limit in the other direction does not block this one
    other = PositionController.from_config(airframe)
    for k in range(200):
        other.step(k * 4000, est, sp, status(limit_neg=(False, False, False, True)))
    assert other.vel_integral_ned[2] == pytest.approx(free.vel_integral_ned[2])


def test_thrust_integrator_stops_at_thrust_ceiling(airframe):
    """Own thrust ceiling: a tiny T_max saturates the climb; I_z must not wind up."""
    est = RigidBody(1.0, (1.0, 1.0, 1.0), pos=(0.0, 0.0, 0.0)).estimate(0)
    weight = airframe.mass_kg * G
    pc = PositionController.from_config(airframe, thrust_max_n=1.05 * weight)
    for k in range(200):
        a = pc.step(k * 4000, est, traj((0.0, 0.0, -10.0)))
    assert pc.saturated_up
    assert a.thrust_n == pytest.approx(1.05 * weight)
    assert pc.vel_integral_ned[2] == 0.0


def test_horizontal_integrator_tracking_anti_windup(airframe):
    """Under the tilt limit the xy integrator stays far below what free integration gives."""
    af = with_gains(airframe, max_tilt_deg=10.0, max_accel_xy_m_s2=20.0)
    est = RigidBody(1.0, (1.0, 1.0, 1.0), pos=(0.0, 0.0, -10.0)).estimate(0)
    sp = traj((NAN, NAN, -10.0), (8.0, 0.0, NAN))
    pc = PositionController.from_config(af)
    for k in range(500):
        pc.step(k * 4000, est, sp)
    assert pc.saturated_xy
    free_integral = min(af.gains.vel_xy.i * 8.0 * 2.0, af.gains.vel_xy.i_limit)
    assert pc.vel_integral_ned[0] < 0.1 * free_integral


def test_repeated_timestamp_does_not_integrate(airframe):
    est = RigidBody(1.0, (1.0, 1.0, 1.0)).estimate(0)
    rc = RateController.from_config(airframe)
    sp = RateSetpoint(0, np.array([1.0, 0.0, 0.0]), 20.0)
    rc.step(1000, est, sp)
    i1 = rc.integral[0]
    rc.step(1000, est, sp)
    assert rc.integral[0] == i1
    rc.reset()
    assert rc.integral[0] == 0.0
