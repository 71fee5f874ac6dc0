"""The Kalman-filter bank (ftcstack.fdd.kf_bank) on the NPS UUV steering model of Nabil, Sobaih &
Abou Zalam, "Active Fault Tolerant Control of Unmanned Underwater Vehicles", Int. J. Automation
and Power Engineering 2(3), 2013: fault gamma = 0.75 on actuator 2 (stern rudder) at sample k = 50.

Bank (7 filters, states padded to [v, r, psi, gamma_a | gamma_s ...]): no-fault; actuator group
(gamma_a1, gamma_a2 as augmented states: x+ = A x + B u - B diag(u) gamma_a); actuator 1;
actuator 2; sensor group (y = (I - Gamma_s) C x, linearised at the prior: an EKF step);
sensor 1; sensor 2. Heading reference 20 deg, closed loop u = -K x_hat + N psi_ref with K
placing eig(A - B K) at {0.9158, 0.9094, 0.95} (checked: the paper's third eigenvalue 1 is not
stabilising and its printed gains do not place these eigenvalues) on the no-fault estimate.

Decision rules (the ones ftcstack.fdd.actuators uses): *detected* when the no-fault filter's NIS
averaged over 5 samples exceeds the chi-square 99.9 % quantile (10 dof / 5); a hypothesis filter
*fires* when its fault estimate is significant (gamma > 0.1 and > 3 sigma) while its averaged
NIS is consistent (below the same threshold); the first single-component filter to fire after
detection is the isolated one. Runtime ~0.1 s.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import place_poles

from ftcstack.fdd.kf_bank import KalmanFilterBank, ScalarParameterBank, chi2_quantile

A = np.array([[0.9378, -0.1366, 0], [0.005592, 0.9541, 0], [0.0002848, 0.09769, 1]])
B = np.array([[0.01521, -0.02777], [0.01884, 0.02943], [0.0009488, 0.001484]])
C = np.array([[0, 1, 0], [0, 0, 1.0]])
AC = np.array([[-0.6383, -1.4439, 0], [0.0591, -0.4659, 0], [0, 1, 0]])
BC = np.array([[0.1708, -0.2650], [0.1924, 0.302], [0, 0]])
SPECS = (("none", (), ()), ("act_group", (0, 1), ()), ("act1", (0,), ()), ("act2", (1,), ()),
         ("sen_group", (), (0, 1)), ("sen1", (), (0,)), ("sen2", (), (1,)))


def run_uuv(fault_k: int = 50, gamma: float = 0.75, steps: int = 300, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    sw, sv = 1e-5, 1e-4                       # process / measurement noise std
    k_gain = place_poles(A, B, [0.9158, 0.9094, 0.95]).gain_matrix
    g_ss = C[1] @ np.linalg.solve(np.eye(3) - (A - B @ k_gain), B)
    n_fwd = g_ss / (g_ss @ g_ss)              # least-norm feed-forward: psi -> psi_ref
    psi_ref = np.deg2rad(20.0)
    nf, nx = len(SPECS), 5
    p0 = np.zeros((nf, nx, nx))
    q = np.zeros((nf, nx, nx))
    lo = np.full((nf, nx), -np.inf)
    hi = np.full((nf, nx), np.inf)
    for k, (_, acts, sens) in enumerate(SPECS):
        p0[k, :3, :3] = np.eye(3) * 1e-6
        q[k, :3, :3] = np.eye(3) * sw ** 2
        for j in range(3, 3 + len(acts) + len(sens)):
            p0[k, j, j], q[k, j, j], lo[k, j], hi[k, j] = 1.0, 1e-3, 0.0, 1.0
    bank = KalmanFilterBank(np.zeros((nf, nx)), p0, lo, hi)
    r_meas = np.eye(2) * sv ** 2
    x = np.zeros(3)
    gam = np.zeros(2)
    nis_hist, est_hist, std_hist = [], [], []
    for t in range(steps):
        if t == fault_k:
            gam[1] = gamma
        y = C @ x + sv * rng.standard_normal(2)
        xs = bank.states
        h = np.zeros((nf, 2, nx))
        c = np.zeros((nf, 2))
        for k, (_, acts, sens) in enumerate(SPECS):
            h[k, :, :3] = C
            for i, s in enumerate(sens):        # y_s = (1 - g) C_s x, linearised at the prior
                j = 3 + len(acts) + i
                cx, g = C[s] @ xs[k, :3], xs[k, j]
                h[k, s, :3] = C[s] * (1.0 - g)
                h[k, s, j] = -cx
                c[k, s] = cx * g
        nis_hist.append(bank.update(y, h, r_meas, c).copy())
        est_hist.append(bank.states[:, 3:].copy())
        std_hist.append(bank.std()[:, 3:].copy())
        u = -k_gain @ bank.states[0, :3] + n_fwd * psi_ref
        x = A @ x + B @ ((1.0 - gam) * u) + sw * rng.standard_normal(3)
        f = np.tile(np.eye(nx), (nf, 1, 1))
        g_in = np.zeros((nf, nx))
        for k, (_, acts, _s) in enumerate(SPECS):
            f[k, :3, :3] = A
            g_in[k, :3] = B @ u
            for i, a in enumerate(acts):
                f[k, :3, 3 + i] = -B[:, a] * u[a]
        bank.predict(f, q, g_in)
    nis = np.array(nis_hist)
    win = np.array([nis[max(0, i - 4):i + 1].mean(axis=0) for i in range(steps)])
    thr = chi2_quantile(0.999, 10) / 5.0
    est, std = np.array(est_hist), np.array(std_hist)
    det = next((i for i in range(steps) if win[i, 0] > thr), None)
    fires = {}
    for k, (name, acts, sens) in enumerate(SPECS[1:], start=1):
        m = len(acts) + len(sens)
        g, s = est[:, k, :m].max(axis=1), std[:, k, :m].max(axis=1)
        ok = (g > 0.1) & (g > 3.0 * s) & (win[:, k] < thr)
        fires[name] = [i for i in range(det or steps, steps) if ok[i]]
    return {"det": det, "fires": fires, "est": est, "nis": nis, "win": win, "thr": thr,
            "k_gain": k_gain}


def test_uuv_model_is_the_zoh_of_the_continuous_one() -> None:
    from scipy.linalg import expm
    m = np.zeros((5, 5))
    m[:3, :3], m[:3, 3:] = AC, BC
    e = expm(m * 0.1)
    assert np.allclose(e[:3, :3], A, atol=1e-4) and np.allclose(e[:3, 3:], B, atol=1e-5)


def test_bank_detects_isolates_and_estimates_actuator_2() -> None:
    out = run_uuv()
    eig = np.sort(np.linalg.eigvals(A - B @ out["k_gain"]).real)
    assert np.allclose(eig, [0.9094, 0.9158, 0.95], atol=1e-6)
    det, fires = out["det"], out["fires"]
    # detected at the fault (the fault acts on x(51), seen in y(51)), not before
    assert det is not None and 50 <= det <= 53, det
    assert out["win"][:50, 0].max() < out["thr"]
    # the actuator-group and actuator-2 filters fire right away; actuator 1 never does
    assert fires["act_group"] and fires["act_group"][0] <= det + 12, fires["act_group"][:3]
    assert fires["act2"] and fires["act2"][0] <= det + 2, fires["act2"][:3]
    assert not fires["act1"]
    # isolation = the first single-component filter to fire: actuator 2, before any sensor one
    first = {n: f[0] for n, f in fires.items() if f and n != "act_group" and n != "sen_group"}
    assert min(first, key=first.get) == "act2", first
    for name in ("sen_group", "sen1", "sen2"):
        assert not fires[name] or fires[name][0] > fires["act2"][0], (name, fires[name][:3])
    # the sensor hypotheses do not explain the fault: their NIS over the 10 samples after
    # detection is several times the actuator-2 filter's
    idx = {n: i for i, (n, _, _) in enumerate(SPECS)}
    window = slice(det, det + 10)
    cum = out["nis"][window].sum(axis=0)
    for name in ("sen1", "sen2", "act1", "none"):
        assert cum[idx[name]] > 3.0 * cum[idx["act2"]], (name, cum)
    # known limit: the sensor-GROUP hypothesis (both outputs scaled, x free) is flexible enough
    # to explain this fault about as well once it has adapted (it fires 2 samples after
    # actuator 2); the isolation rule (first to fire) still picks actuator 2
    # the estimate converges near 0.75 (paper: 0.74995) in the single and the group filter
    g2 = out["est"][:, idx["act2"], 0]
    assert abs(g2[-1] - 0.75) < 0.01, g2[-1]
    assert np.all(np.abs(g2[-50:] - 0.75) < 0.02)
    assert abs(out["est"][-1, idx["act_group"], 1] - 0.75) < 0.05
    assert out["est"][-1, idx["act_group"], 0] < 0.15


def test_no_fault_no_detection() -> None:
    out = run_uuv(fault_k=10_000)
    assert out["det"] is None or out["det"] >= 300


def test_scalar_bank_equals_the_general_bank() -> None:
    """ScalarParameterBank's Sherman-Morrison update == KalmanFilterBank with n = 1."""
    rng = np.random.default_rng(3)
    m, k = 4, 6
    s = rng.uniform(0.5, 2.0, m)
    fast = ScalarParameterBank(k, p0=0.7)
    gen = KalmanFilterBank(np.zeros((k, 1)), np.full((k, 1, 1), 0.7))
    for _ in range(20):
        h = rng.standard_normal((m, k))
        nu = rng.standard_normal(m)
        fast.predict(0.01)
        gen.predict(None, np.full((k, 1, 1), 0.01))
        nis_fast = fast.update(nu, h, 1.0 / s)
        nis_gen = gen.update(nu, np.transpose(h)[:, :, None], np.diag(s))
        assert np.allclose(nis_fast, nis_gen) and np.allclose(fast.theta, gen.states[:, 0])
        assert np.allclose(fast.p, gen.p[:, 0, 0])


def test_chi2_quantile_matches_scipy() -> None:
    from scipy.stats import chi2
    for dof in (2, 4, 10, 40):
        for p in (0.99, 0.999, 1 - 1e-6):
            assert abs(chi2_quantile(p, dof) / chi2.ppf(p, dof) - 1.0) < 1e-9
