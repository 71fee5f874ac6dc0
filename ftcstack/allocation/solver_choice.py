"""Which QP solver the allocator uses, from a measurement: run :func:`compare_solvers`.

    python -c "from ftcstack.allocation.solver_choice import compare_solvers; compare_solvers()"

Benchmark problem: the octocopter (octo_x8_coax, 4 x 8, lower coaxial rotors at 0.8 thrust
efficiency), 400 random problems, half feasible (hover-like demands), half saturated (large
yaw, roll/pitch or thrust; every third of those with a dead or weak motor), thrust bounds
varying per problem, random reliability weights W_u in [0.5, 2].

Part A, the single-level bounded problem that every QP backend can take:
    min ||W_v (B_eff u - v)||^2 + eps ||W_u u||^2,  u_min <= u <= u_max,  eps = 1e-6,
W_v = 1 / row norm of B. Reference: scipy.optimize.lsq_linear (BVLS, tol 1e-14) on the stacked
problem [W_v B_eff; sqrt(eps) W_u] u = [W_v v; 0]. Part B, the allocator's lexicographic
problem (roll/pitch > thrust > yaw > ||W_u u||, :mod:`ftcstack.allocation.allocator`), whole
``ControlAllocator.step`` including the topics, against :func:`reference_lexicographic` (BVLS,
LPs and a KKT-checked active-set method; no daqp). Times: one call each, median and p99 over
the problems, through the Python interfaces, on this 2-core machine. Errors: max |u - u_ref| (N)
and max |B_eff (u - u_ref)| over all problems; qpsolvers backends at their default tolerances
(the eps-regularised problem is ill-conditioned in B's null space, so a loose solver can be
far off in u while close in B u).

Measured (numpy 2.4, daqp 0.11.0, qpsolvers 4.13; run-to-run spread ~10 % on medians):

    A: single-level QP                  median us   p99 us   max|du| N   max|B du|
    daqp.Model direct (update H,f,bnds)       5.4      15.3     2.0e-09     1.3e-09
    daqp.solve direct (cold)                  5.0       9.5     1.6e-09     1.3e-09
    qpsolvers: daqp                          14.5      41.0     1.6e-09     1.3e-09
    qpsolvers: quadprog                      24.9     115.3     1.3e-09     3.6e-12
    qpsolvers: proxqp                        25.4     114.1     3.1e+00     7.7e-05
    qpsolvers: piqp                          25.4      95.7     6.7e-01     2.7e-05
    qpsolvers: qpalm                        317.1     658.4     4.1e+00     8.2e-04
    qpsolvers: highs                        387.7     697.6     7.2e-01     5.9e-06
    qpsolvers: cvxopt                       423.9     709.9     3.2e+00     7.5e-03
    qpsolvers: osqp                         459.0     754.7     5.4e+00     1.5e-01
    qpsolvers: clarabel                     564.1     872.2     9.3e-01     9.7e-05
    qpsolvers: scs                         1051.2    1579.0     6.6e+00     2.7e-02
    B: lexicographic ControlAllocator.step
    independent problems (B_eff, W_u,
      bounds and demand change every call)   35.0     102.1     4.4e-07     3.6e-07
    250 Hz hover sequence (unsaturated)      12.6      58.7     1.8e-14     3.7e-14
    250 Hz sequence, yaw saturated           22.4      70.1     7.2e-08     5.2e-10

Choice: **DAQP called directly** through two reused ``daqp.Model`` workspaces. It is the
fastest (a dual active-set method in C: ~2-5 us per solve here, the rest of a step is Python),
exact to round-off where the active set is found, and the only solver here that solves the
hierarchical (lexicographic) QP natively (``break_points``), which the strict priorities need:
with any other backend each priority level would be a separate QP (3-4 per step). The
qpsolvers wrapper costs ~10 us per call in problem checks and conversions (more than the solve);
quadprog is as accurate but cold-starts every call and has no priorities; proxqp and piqp are
as fast as quadprog but inaccurate in u at default tolerances on this ill-conditioned problem;
HiGHS (a general sparse LP/QP code), the interior-point solvers (clarabel, cvxopt) and the
ADMM / augmented-Lagrangian ones (osqp, scs, qpalm) are 20-70x slower than daqp through the same
wrapper on this tiny dense problem, and the ADMM ones are also inaccurate at their defaults.
The allocator imports daqp only; qpsolvers and the other backends serve this measurement
(compare_solvers skips any backend that is not installed).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable

import numpy as np
from scipy.optimize import lsq_linear

from ftcstack.allocation.allocator import ControlAllocator
from ftcstack.allocation.effectiveness import multirotor_effectiveness
from ftcstack.config import load_airframe

EPS = 1e-6


def _problems(n: int, seed: int, b: np.ndarray, weight_n: float) -> list[dict]:
    """Random octo problems: even index feasible-ish (hover), odd index saturated."""
    rng = np.random.default_rng(seed)
    n_a = b.shape[1]
    out = []
    for k in range(n):
        u_max = np.full(n_a, rng.uniform(6.5, 9.3))
        u_min = np.full(n_a, rng.uniform(0.04, 0.4))
        e = np.ones(n_a)
        if k % 2 == 0:
            v = np.array([rng.normal(0, 0.2), rng.normal(0, 0.2), rng.normal(0, 0.05),
                          weight_n * rng.uniform(0.8, 1.3)])
        else:
            v = np.array([rng.normal(0, 1.0), rng.normal(0, 1.0), rng.normal(0, 0.5),
                          weight_n * rng.uniform(0.3, 2.5)])
            if k % 3 == 0:
                e[rng.integers(n_a)] = rng.choice([0.0, rng.uniform(0.3, 0.9)])
        out.append({"v": v, "u_min": u_min, "u_max": u_max, "e": e,
                    "w": rng.uniform(0.5, 2.0, n_a)})
    return out


def _single_level_data(b: np.ndarray, p: dict) -> tuple[np.ndarray, ...]:
    a = b * p["e"]
    wv = 1.0 / np.linalg.norm(b, axis=1)
    aw = wv[:, None] * a
    bw = wv * p["v"]
    h = aw.T @ aw + EPS * np.diag(p["w"] ** 2)
    f = -aw.T @ bw
    return aw, bw, h, f


def reference_single_level(b: np.ndarray, p: dict) -> np.ndarray:
    """lsq_linear on the stacked weighted problem (tight tolerance)."""
    aw, bw, _, _ = _single_level_data(b, p)
    stacked = np.vstack([aw, np.sqrt(EPS) * np.diag(p["w"])])
    rhs = np.concatenate([bw, np.zeros(b.shape[1])])
    return lsq_linear(stacked, rhs, bounds=(p["u_min"], p["u_max"]), method="bvls",
                      tol=1e-14, lsq_solver="exact").x


def reference_lexicographic(b: np.ndarray, p: dict) -> np.ndarray:
    """The lexicographic solution for roll/pitch > thrust > yaw > ||W_u u||, without daqp:
    roll/pitch by BVLS, the thrust and yaw intervals attainable with the levels above held by
    two LPs each (HiGHS), achieved = demand clipped to them, then min ||W_u u||^2 s.t.
    B_eff u = achieved and the bounds by a primal active-set method from an LP-feasible point,
    stopped when its KKT conditions hold."""
    from scipy.optimize import linprog

    a_mat = b * p["e"]
    lo, hi, v, w = p["u_min"], p["u_max"], p["v"], p["w"]
    bnds = list(zip(lo, hi))
    ach = np.zeros(4)
    ach[:2] = a_mat[:2] @ lsq_linear(a_mat[:2], v[:2], bounds=(lo, hi), method="bvls",
                                     tol=1e-15, lsq_solver="exact").x
    held = [0, 1]
    for axis in (3, 2):
        low = linprog(a_mat[axis], A_eq=a_mat[held], b_eq=ach[held], bounds=bnds, method="highs")
        high = linprog(-a_mat[axis], A_eq=a_mat[held], b_eq=ach[held], bounds=bnds,
                       method="highs")
        ach[axis] = min(max(v[axis], low.fun), -high.fun)
        held.append(axis)
    u = np.clip(linprog(np.zeros(lo.size), A_eq=a_mat, b_eq=ach, bounds=bnds,
                        method="highs").x, lo, hi)
    w2 = w * w
    state = np.where(u <= lo + 1e-10, -1, np.where(u >= hi - 1e-10, 1, 0))
    for _ in range(200):
        free = state == 0
        u = np.where(state == -1, lo, np.where(state == 1, hi, u))
        ef = a_mat[:, free]
        lam = np.linalg.lstsq((ef / w2[free]) @ ef.T, ach - a_mat[:, ~free] @ u[~free],
                              rcond=1e-13)[0]
        target = u.copy()
        target[free] = (ef.T @ lam) / w2[free]
        step = target - u
        if np.abs(step).max() < 1e-9:
            u = np.clip(target, lo, hi)
            g = w2 * u - a_mat.T @ lam
            bad = np.where(((state == -1) & (g < -1e-12)) | ((state == 1) & (g > 1e-12)))[0]
            if bad.size == 0:
                return u
            state[bad[np.argmax(np.abs(g[bad]))]] = 0
            continue
        alpha, block = 1.0, -1
        for i in np.where(free & (np.abs(step) > 0))[0]:
            t = ((lo[i] if step[i] < 0 else hi[i]) - u[i]) / step[i]
            if t < alpha:
                alpha, block = max(t, 0.0), i
        u = u + alpha * step
        if block >= 0:
            state[block] = -1 if step[block] < 0 else 1
    raise RuntimeError("reference active-set method did not converge")


def _time_calls(fn: Callable[[dict], np.ndarray], problems: list[dict], refs: list[np.ndarray],
                b: np.ndarray) -> tuple[float, float, float, float]:
    """(median us, p99 us, max |u - u_ref|, max |B_eff (u - u_ref)|) over the problems."""
    times, errs, errs_v = [], [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for p, r in zip(problems, refs):
            t0 = time.perf_counter_ns()
            x = fn(p)
            times.append(time.perf_counter_ns() - t0)
            if x is None or not np.all(np.isfinite(x)):
                errs.append(np.inf)
                errs_v.append(np.inf)
            else:
                errs.append(float(np.abs(x - r).max()))
                errs_v.append(float(np.abs((b * p["e"]) @ (x - r)).max()))
    t = np.array(times) / 1e3
    return float(np.median(t)), float(np.percentile(t, 99)), max(errs), max(errs_v)


def compare_solvers(
    n_problems: int = 400, seed: int = 0, print_fn: Callable[[str], None] = print,
) -> dict[str, tuple[float, float, float, float]]:
    """Time and check every available solver on random octo problems (module docstring).

    Returns {name: (median_us, p99_us, max |u - u_ref| (N), max |B_eff (u - u_ref)|)} and
    prints a table."""
    airframe = load_airframe("octo_x8_coax")
    b = multirotor_effectiveness(airframe)
    weight = airframe.mass_kg * 9.80665
    problems = _problems(n_problems, seed, b, weight)
    refs = [reference_single_level(b, p) for p in problems]
    data = [_single_level_data(b, p) for p in problems]
    for p, d in zip(problems, data):
        p["_qp"] = d
    results: dict[str, tuple[float, float, float, float]] = {}
    _time_qp_solvers(problems, refs, b, data, print_fn, results)
    _time_allocator(airframe, problems, b, weight, n_problems, results)
    print_fn(f"{'solver':50s} {'median us':>9s} {'p99 us':>8s} {'max|du| N':>10s} "
             f"{'max|B du|':>10s}")
    for name, (med, p99, err, err_v) in results.items():
        print_fn(f"{name:50s} {med:9.1f} {p99:8.1f} {err:10.1e} {err_v:10.1e}")
    return results


def _time_qp_solvers(problems: list[dict], refs: list, b: np.ndarray, data: list,
                     print_fn: Callable[[str], None], results: dict) -> None:
    """The single-level QP through DAQP directly and every qpsolvers backend."""
    import daqp

    n_a = b.shape[1]
    empty = np.zeros((0, n_a))
    model = daqp.Model()
    _, _, h0, f0 = data[0]
    model.setup(h0, f0, empty, problems[0]["u_max"].copy(), problems[0]["u_min"].copy())

    def daqp_model(p: dict) -> np.ndarray | None:
        _, _, h, f = p["_qp"]
        model.update(H=h, f=f, bupper=p["u_max"], blower=p["u_min"])
        x, _, flag, _ = model.solve()
        return x if flag >= 1 else None

    def daqp_cold(p: dict) -> np.ndarray | None:
        _, _, h, f = p["_qp"]
        x, _, flag, _ = daqp.solve(h, f, empty, p["u_max"], p["u_min"])
        return x if flag >= 1 else None

    results["daqp.Model direct (update H, f, bounds)"] = _time_calls(daqp_model, problems, refs, b)
    results["daqp.solve direct (cold)"] = _time_calls(daqp_cold, problems, refs, b)

    try:
        import qpsolvers
        backends = list(qpsolvers.available_solvers)
    except ImportError:  # pragma: no cover - qpsolvers is a dependency
        backends = []
    for name in backends:
        def via_qpsolvers(p: dict, name: str = name) -> np.ndarray | None:
            _, _, h, f = p["_qp"]
            return qpsolvers.solve_qp(h, f, lb=p["u_min"], ub=p["u_max"], solver=name,
                                      **({"output_flag": False} if name == "highs" else {}))
        try:
            results[f"qpsolvers: {name}"] = _time_calls(via_qpsolvers, problems, refs, b)
        except Exception as err:  # a backend that cannot take the problem is reported, not fatal
            print_fn(f"qpsolvers: {name} failed: {err}")



def _time_allocator(airframe, problems: list[dict], b: np.ndarray, weight: float,  # noqa: ANN001
                    n_problems: int, results: dict) -> None:
    """The lexicographic allocator on the independent problems and two 250 Hz sequences."""
    n_a = b.shape[1]
    lex_refs = [reference_lexicographic(b, p) for p in problems]
    alloc = ControlAllocator.from_airframe(airframe)
    clock = [0]

    def allocator_step(p: dict) -> np.ndarray:
        clock[0] += 4000
        sp, _ = alloc.step(clock[0], p["v"], p["u_min"], p["u_max"], p["e"], p["w"])
        return sp.effort

    results["B: ControlAllocator.step, independent problems"] = _time_calls(
        allocator_step, problems, lex_refs, b)

    # a 250 Hz sequence (slowly varying demand, fixed bounds/weights): hover, then yaw saturated
    seq_alloc = ControlAllocator.from_airframe(airframe)
    for label, yaw0 in (("hover sequence", 0.0), ("yaw-saturated sequence", 0.6)):
        seq = []
        for k in range(n_problems):
            v = np.array([0.05 * np.sin(k / 50), 0.05 * np.cos(k / 70),
                          yaw0 + 0.02 * np.sin(k / 30), weight * (1 + 0.05 * np.sin(k / 90))])
            seq.append({"v": v, "u_min": np.full(n_a, 0.07), "u_max": np.full(n_a, 9.0),
                        "e": np.ones(n_a), "w": np.ones(n_a)})
        seq_refs = [reference_lexicographic(b, p) for p in seq]

        def seq_step(p: dict) -> np.ndarray:
            clock[0] += 4000
            return seq_alloc.step(clock[0], p["v"], p["u_min"], p["u_max"])[0].effort

        results[f"B: ControlAllocator.step, {label}"] = _time_calls(seq_step, seq, seq_refs, b)


if __name__ == "__main__":
    compare_solvers()
