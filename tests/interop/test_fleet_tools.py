"""Fleet ground tools: the FLEET LOG reader and fleet figures
(gcs_tools.fleet_analysis), the zenoh ground monitor (gcs_tools.fleet_monitor) and the fleet
plot (gcs_tools.fleet_plot).

The analysis tests use synthetic logs with known motion, so the figures are exact. The monitor
tests start FleetLink members in this process on 127.0.0.1 (a free TCP port, multicast scouting
off) and the monitor as a subprocess; every link and process started here is closed here."""

from __future__ import annotations

import math
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from gcs_tools import fleet_analysis as fa
from gcs_tools.fleet_analysis import FLEET_LOG_COLUMNS, load_fleet, read_fleet_log

ROOT = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))

# the fleet log's column list, verbatim
CONTRACT_COLUMNS = """
  t_s wall_s sysid
  truth.pos_n_m truth.pos_e_m truth.pos_d_m truth.vel_n_m_s truth.vel_e_m_s truth.vel_d_m_s
  est.pos_n_m est.pos_e_m est.pos_d_m est.vel_n_m_s est.vel_e_m_s est.vel_d_m_s
  fleet.weight fleet.active fleet.n_alive fleet.n_members fleet.n_weighted fleet.n_supported
  fleet.r_eff_m fleet.r0_m fleet.centroid_n_m fleet.centroid_e_m fleet.centroid_d_m
  fleet.acc_n_m_s2 fleet.acc_e_m_s2 fleet.acc_d_m_s2 fleet.vsp_n_m_s fleet.vsp_e_m_s fleet.vsp_d_m_s
  fleet.rx fleet.dropped_malformed fleet.dropped_stale fleet.dropped_out_of_order fleet.joined
  fleet.left status.nav_state status.armed status.landed_state fleet.r0_law_m
""".split()

WALL0 = 1_765_000_000.0


# -- synthetic logs ---------------------------------------------------------------------------
def _write_log(path: Path, sysid: int, times: np.ndarray,
               row: Callable[[float], dict[str, float]], torn_tail: str | None = None) -> Path:
    """A FLEET LOG with one row per wall time ``WALL0 + t`` (t in ``times``); ``row(t)`` gives
    the non-default fields; ``torn_tail``: a partial last line (no newline), as after SIGKILL."""
    lines = [",".join(FLEET_LOG_COLUMNS)]
    for t in times:
        vals = dict.fromkeys(FLEET_LOG_COLUMNS, 0.0)
        vals.update({"t_s": t, "wall_s": WALL0 + t, "sysid": sysid, "fleet.weight": 1.0,
                     "fleet.active": 1.0, "fleet.r0_m": 1.5, "fleet.r_eff_m": 3.0})
        vals.update(row(float(t)))
        lines.append(",".join(repr(float(vals[c])) for c in FLEET_LOG_COLUMNS))
    text = "\n".join(lines) + "\n"
    if torn_tail is not None:
        text += torn_tail
    path.write_text(text)
    return path


def _grid(t0: float, t1: float) -> np.ndarray:
    return np.round(np.arange(round((t1 - t0) * 10) + 1) * 0.1 + t0, 9)


def _fleet_logs(tmp: Path) -> list[Path]:
    """Three members, truth in the fleet frame (t: wall time since WALL0, s):

    * sysid 1: rows 0..10 s; at (t, 0, -10), v (1, 0, 0) except v_d = 0.3 in the row at 5.0;
      its estimate NaN before 1 s, then truth + (0, 0.5, 0);
    * sysid 2: rows 0.05..10.05 s (offset); at (t, 4, -10), v (1, 0, 0); w = 1, 0.5 from 3.0,
      0 from 8.0; vehicle clock t_s = 100 + 2 (t - 0.05) (booted elsewhere, speed-up 2);
    * sysid 3: rows 0..6.0 s then killed mid-line; at (3 + 1.5 t, 0, -10), v_n 1.5 up to 3.9,
      from 4.0 at (5 + t, 0, -10), v_n 1.
    """
    def m1(t: float) -> dict[str, float]:
        est = ({} if t >= 1.0 - 1e-9 else
               {f"est.pos_{a}_m": math.nan for a in "ned"} | {f"est.vel_{a}_m_s": math.nan
                                                           for a in "ned"})
        base = {"truth.pos_n_m": t, "truth.pos_d_m": -10.0, "truth.vel_n_m_s": 1.0,
                "truth.vel_d_m_s": 0.3 if abs(t - 5.0) < 1e-9 else 0.0,
                "est.pos_n_m": t, "est.pos_e_m": 0.5, "est.pos_d_m": -10.0,
                "est.vel_n_m_s": 1.0}
        return base | est

    def m2(t: float) -> dict[str, float]:
        w = 1.0 if t < 3.0 else 0.5 if t < 8.0 else 0.0
        return {"t_s": 100.0 + 2.0 * (t - 0.05), "truth.pos_n_m": t, "truth.pos_e_m": 4.0,
                "truth.pos_d_m": -10.0, "truth.vel_n_m_s": 1.0, "est.pos_n_m": t,
                "est.pos_e_m": 4.0, "est.pos_d_m": -10.0, "est.vel_n_m_s": 1.0,
                "fleet.weight": w, "fleet.n_supported": 1.0 if 0 < w < 1 else 0.0}

    def m3(t: float) -> dict[str, float]:
        n, vn = (3.0 + 1.5 * t, 1.5) if t < 4.0 - 1e-9 else (5.0 + t, 1.0)
        return {"truth.pos_n_m": n, "truth.pos_d_m": -10.0, "truth.vel_n_m_s": vn,
                "est.pos_n_m": n, "est.pos_d_m": -10.0, "est.vel_n_m_s": vn}

    return [_write_log(tmp / "i0.fleet.csv", 1, _grid(0.0, 10.0), m1),
            _write_log(tmp / "i1.fleet.csv", 2, _grid(0.05, 10.05), m2),
            _write_log(tmp / "i2.fleet.csv", 3, _grid(0.0, 6.0), m3,
                       torn_tail=f"6.1,{WALL0 + 6.1!r},3.0,11.1,0.0,-1")]


@pytest.fixture
def trace(tmp_path: Path) -> fa.FleetTrace:
    return load_fleet(_fleet_logs(tmp_path))


# -- reader -----------------------------------------------------------------------------------
def test_columns_are_the_contracts() -> None:
    assert FLEET_LOG_COLUMNS == tuple(CONTRACT_COLUMNS)
    assert len(FLEET_LOG_COLUMNS) == 42 == len(set(FLEET_LOG_COLUMNS))
    assert fa.STEP_COLUMNS <= set(FLEET_LOG_COLUMNS)


def test_reader_drops_a_torn_last_line_and_reads_nan(tmp_path: Path) -> None:
    logs = _fleet_logs(tmp_path)
    m3 = read_fleet_log(logs[2])
    assert set(m3) == set(FLEET_LOG_COLUMNS)
    assert len(m3["t_s"]) == 61 and m3["t_s"][-1] == pytest.approx(6.0)
    m1 = read_fleet_log(logs[0])
    assert len(m1["t_s"]) == 101
    assert np.isnan(m1["est.pos_n_m"][:10]).all() and np.isfinite(m1["est.pos_n_m"][10:]).all()
    # a torn last line with the full field count (a number cut short) is dropped too
    text = logs[0].read_text()
    logs[0].write_text(text + text.splitlines()[-1][:-3])
    assert len(read_fleet_log(logs[0])["t_s"]) == 101
    # a bad line that is not the last one is an error, not silently skipped
    lines = text.splitlines()
    lines[5] = lines[5].replace(",", ";", 3)
    logs[0].write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match="line 6"):
        read_fleet_log(logs[0])
    head = tmp_path / "head.fleet.csv"
    head.write_text(",".join(FLEET_LOG_COLUMNS) + "\n")
    assert all(v.shape == (0,) for v in read_fleet_log(head).values())
    (tmp_path / "torn_header.csv").write_text("t_s,wall")
    with pytest.raises(ValueError, match="no header"):
        read_fleet_log(tmp_path / "torn_header.csv")


# -- trace and figures ------------------------------------------------------------------------
def test_grid_presence_and_interpolation(trace: fa.FleetTrace) -> None:
    t = trace.t_wall
    assert trace.wall0 == WALL0 and len(t) == 101 and t[-1] == pytest.approx(10.0)
    assert trace.rate_hz == pytest.approx(10.0)
    assert list(trace.sysids) == [1, 2, 3]
    assert trace.present[:, 0].all()
    assert not trace.present[0, 1] and trace.present[1:, 1].all()      # first row at 0.05
    assert trace.present[:61, 2].all() and not trace.present[61:, 2].any()   # killed at 6.0
    assert trace.t_all == pytest.approx(0.1)
    assert np.isnan(trace.pos_truth[70, 2]).all() and not trace.active[70, 2]
    assert trace.active[70, :2].all()
    # linear between member 2's rows (0.05 apart from the grid), exact for its linear motion
    np.testing.assert_allclose(trace.pos_truth[1:, 1, 0], t[1:], atol=1e-5)
    np.testing.assert_allclose(trace.pos_truth[:61, 2, 0], np.where(t[:61] < 4, 3 + 1.5 * t[:61],
                                                                      5 + t[:61]), atol=1e-5)
    # weights by the previous sample: 1 at 3.0 (row 2.95), 0.5 at 3.1 (row 3.05), never 0.75
    assert trace.weight[30, 1] == 1.0 and trace.weight[31, 1] == 0.5
    assert set(np.unique(trace.weight[1:, 1])) == {0.0, 0.5, 1.0}
    assert trace.r0[5, 0] == 1.5 and trace.r_eff[5, 1] == 3.0
    # clocks: member 2's vehicle clock runs at 2x from 100 s
    assert fa.vehicle_time_at(trace, 1, 5.0) == pytest.approx(109.9)
    assert fa.wall_time_at(trace, 1, 109.9) == pytest.approx(5.0)
    np.testing.assert_allclose(fa.vehicle_time_at(trace, 1, np.array([0.1, 10.0])),
                               [100.1, 119.9], atol=1e-5)
    assert math.isnan(fa.vehicle_time_at(trace, 2, 7.0))               # member 3 is gone
    assert math.isnan(fa.vehicle_time_at(trace, 1, 0.0))               # member 2 not yet up


def test_distances_over_present_members(trace: fa.FleetTrace) -> None:
    t = trace.t_wall
    d13 = np.where(t < 4, 3 + 0.5 * t, 5.0)
    want_min = np.where(t > 6 + 1e-9, 4.0, np.minimum(d13, 4.0))
    want_min[0] = 3.0                                          # member 2 not present at 0.0
    want_max = np.where(t > 6 + 1e-9, 4.0, np.hypot(d13, 4.0))
    want_max[0] = 3.0
    np.testing.assert_allclose(fa.d_min(trace), want_min, atol=1e-5)
    np.testing.assert_allclose(fa.d_max(trace), want_max, atol=1e-5)
    # estimates: member 1's is NaN before 1 s and 0.5 m east of its truth after
    est_min = fa.d_min(trace, truth=False)
    assert est_min[5] == pytest.approx(math.hypot(3 + 0.5 * 0.5, 4.0))    # members 2-3 only
    assert est_min[80] == pytest.approx(3.5)


def test_speed_spread_and_convergence(trace: fa.FleetTrace) -> None:
    t = trace.t_wall
    spread = fa.speed_spread(trace)
    want = np.where(t < 4 - 1e-9, 0.5, 0.0)
    want[50] = 0.3                                             # member 1's v_d glitch at 5.0
    np.testing.assert_allclose(spread, want, atol=1e-5)
    horiz = fa.speed_spread(trace, horizontal=True)
    assert horiz[50] == pytest.approx(0.0) and horiz[39] == pytest.approx(0.5)
    assert fa.convergence_time(trace, 0.0) == pytest.approx(5.1)          # the glitch resets it
    assert fa.convergence_time(trace, 0.0, hold_s=0.5) == pytest.approx(4.0)
    assert fa.convergence_time(trace, 0.0, hold_s=1.0) == pytest.approx(5.1)   # 5.0 inside
    assert fa.convergence_time(trace, 0.0, horizontal=True) == pytest.approx(4.0)
    assert fa.convergence_time(trace, 6.5) == pytest.approx(6.5)
    assert fa.convergence_time(trace, 7.0) == pytest.approx(7.0)          # 7 + 3 = the end
    assert math.isnan(fa.convergence_time(trace, 7.1))                    # hold runs past 10
    assert math.isnan(fa.convergence_time(trace, 0.0, threshold=0.2, hold_s=20.0))
    assert math.isnan(fa.convergence_time(trace, 0.0, threshold=0.0))


def test_centroid_distance(trace: fa.FleetTrace) -> None:
    c = fa.centroid_distance(trace)
    k7, k9 = 70, 90                       # 7 s: members 1, 2 (w 1, 0.5); 9 s: w2 = 0
    np.testing.assert_allclose(c[k7, :2], [2.0, 2.0], atol=1e-5)
    assert math.isnan(c[k7, 2])
    np.testing.assert_allclose(c[k9, :2], [0.0, 4.0], atol=1e-5)
    cw = fa.centroid_distance(trace, weighted=True)
    np.testing.assert_allclose(cw[k7, :2], [4 / 3, 8 / 3], atol=1e-5)
    # 2 s, all three (w 1): centroid of (2,0), (2,4), (6,0) is (10/3, 4/3)
    np.testing.assert_allclose(c[20], np.hypot([2 - 10 / 3, 2 - 10 / 3, 6 - 10 / 3],
                                               [-4 / 3, 4 - 4 / 3, -4 / 3]), atol=1e-5)


def test_load_fleet_with_an_empty_log_and_bad_input(tmp_path: Path) -> None:
    logs = _fleet_logs(tmp_path)
    empty = tmp_path / "i9.fleet.csv"
    empty.write_text(",".join(FLEET_LOG_COLUMNS) + "\n")
    tr = load_fleet([logs[0], empty])
    assert list(tr.sysids) == [1, 0] and not tr.present[:, 1].any()
    assert np.isnan(fa.d_min(tr)).all()                        # one member present: no pair
    with pytest.raises(ValueError, match="no fleet log has a row"):
        load_fleet([empty])
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not a fleet log"):
        load_fleet([other])


# -- fleet plot -------------------------------------------------------------------------------
def test_fleet_plot_writes_a_png(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    from gcs_tools import fleet_plot

    logs = _fleet_logs(tmp_path)
    tr = load_fleet(logs)
    assert fleet_plot.killed_members(tr) == [2]
    # staggered starts, a common --duration stop: not killed; a log that stops early: killed
    still = lambda t: {"truth.pos_n_m": t}                                  # noqa: E731
    stag = [_write_log(tmp_path / "a.csv", 1, _grid(0.0, 10.0), still),
            _write_log(tmp_path / "b.csv", 2, _grid(0.0, 8.0), lambda t: {"t_s": t + 2.0}),
            _write_log(tmp_path / "c.csv", 3, _grid(0.0, 5.0), still)]
    assert fleet_plot.killed_members(load_fleet(stag)) == [2]
    out = fleet_plot.plot_fleet(logs, tmp_path / "figs" / "fleet.png", r0_m=1.0)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
    assert fleet_plot.main([str(p) for p in logs]) == 0
    assert (tmp_path / "i0.fleet.png").stat().st_size > 20_000
    bad = tmp_path / "other.csv"
    bad.write_text("a,b\n1,2\n")
    assert fleet_plot.main([str(bad), "-o", str(tmp_path / "x.png")]) == 2
    assert fleet_plot.main([str(tmp_path / "missing.csv")]) == 2


# -- ground monitor ---------------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_flag_names() -> None:
    from gcs_tools.fleet_monitor import flag_names
    assert flag_names(0) == "-"
    assert flag_names(0b0011) == "ARMED|AIR"
    assert flag_names(0b1111) == "ARMED|AIR|ACT_FAULT|GROUNDED"
    assert flag_names(0b1_0000_1000) == "GROUNDED|BIT8"


class _Members:
    """FleetLink members in this process publishing fixed states at 20 Hz (one thread)."""

    def __init__(self, fleet: str, endpoint: str, spec: dict[int, dict]) -> None:
        from ftcstack.fleet.link import FleetLink
        self.links = {}
        self.spec = spec
        self._stop = threading.Event()
        try:
            for k, sid in enumerate(sorted(spec)):
                kw = {"listen": [endpoint]} if k == 0 else {"connect": [endpoint]}
                self.links[sid] = FleetLink(fleet, sid, **kw)
        except BaseException:
            self.close()
            raise
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        from ftcstack.topics import FleetMemberState
        seq = 0
        while not self._stop.is_set():
            seq += 1
            for sid, link in list(self.links.items()):
                s = self.spec[sid]
                try:
                    link.publish(FleetMemberState(
                        sid, seq, 1000 * seq, np.array(s["pos"], float), np.array(s["vel"], float),
                        math.radians(s.get("hdg", 0.0)), s["w"], 0.995, 250.0, s["flags"]))
                except Exception:  # noqa: BLE001 - a link closed by the test
                    pass
            self._stop.wait(0.05)

    def drop(self, sid: int) -> None:
        self.links.pop(sid).close()

    def close(self) -> None:
        self._stop.set()
        if hasattr(self, "_thread"):
            self._thread.join(timeout=2)
        for link in self.links.values():
            link.close()
        self.links.clear()


SPEC = {1: {"pos": (0.0, 0.0, -10.0), "vel": (1.0, 0.0, 0.0), "w": 1.0, "flags": 0b0011,
            "hdg": 90.0},
        2: {"pos": (3.0, 0.0, -10.0), "vel": (1.0, 0.5, 0.0), "w": 0.4, "flags": 0b0111},
        3: {"pos": (0.0, 4.0, -10.0), "vel": (1.0, 0.0, 0.0), "w": 0.0, "flags": 0b1000}}


def _monitor(*args: str) -> list[str]:
    return [sys.executable, "-m", "gcs_tools.fleet_monitor", *args]


def _rows(block: list[str]) -> dict[int, list[str]]:
    """The member rows of a printed table, by sysid."""
    return {int(ln.split()[0]): ln.split() for ln in block if ln.split() and ln.split()[0].isdigit()}


@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{_free_port()}"


def test_monitor_once_and_status(endpoint: str) -> None:
    pytest.importorskip("zenoh")
    members = _Members("mon", endpoint, SPEC)
    try:
        once = subprocess.Popen(_monitor("--fleet", "mon", "--once", "--duration", "1.5",
                                         "--zenoh-connect", endpoint), env=ENV, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        stat = subprocess.Popen(_monitor("--fleet", "mon", "--status", "--duration", "2",
                                         "--zenoh-connect", endpoint), env=ENV, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        out, err = once.communicate(timeout=20)
        s_out, s_err = stat.communicate(timeout=20)
    finally:
        for p in (locals().get("once"), locals().get("stat")):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(timeout=5)
        members.close()
    assert once.returncode == 0, err
    rows = _rows(out.splitlines())
    assert sorted(rows) == [1, 2, 3], out
    # sysid alive age pos_n pos_e pos_d speed hdg weight flags R_g RMT
    assert [rows[s][1] for s in (1, 2, 3)] == ["yes"] * 3
    assert [float(rows[s][8]) for s in (1, 2, 3)] == [1.0, 0.4, 0.0]
    assert [rows[s][9] for s in (1, 2, 3)] == ["ARMED|AIR", "ARMED|AIR|ACT_FAULT", "GROUNDED"]
    assert rows[2][3:6] == ["3.00", "0.00", "-10.00"] and rows[1][7] == "90"
    assert float(rows[2][6]) == pytest.approx(math.hypot(1.0, 0.5), abs=0.01)
    assert rows[1][10] == "0.9950" and rows[1][11] == "250"
    assert all(0 <= float(rows[s][2]) < 1.0 for s in rows)
    fleet_line = [ln for ln in out.splitlines() if ln.startswith("members alive")][0]
    assert "members alive 3" in fleet_line and "D_min 3.00 m" in fleet_line
    assert "D_max 5.00 m" in fleet_line and "speed spread 0.50 m/s" in fleet_line
    assert "/ 0 malformed" in fleet_line
    assert stat.returncode == 0, s_err
    import json
    replies = [json.loads(ln) for ln in s_out.splitlines()]
    assert [r["responder"] for r in replies] == [1, 2, 3]
    assert all(len(ln) < 2000 and ": " not in ln for ln in s_out.splitlines())   # compact


def test_monitor_live_shows_a_member_leave_and_stops_on_ctrl_c(endpoint: str) -> None:
    pytest.importorskip("zenoh")
    members = _Members("live", endpoint, SPEC)
    proc = subprocess.Popen(_monitor("--fleet", "live", "--interval", "0.2", "--duration", "15",
                                     "--zenoh-connect", endpoint), env=ENV, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    blocks: queue.Queue[list[str]] = queue.Queue()

    def reader() -> None:
        block: list[str] = []
        for line in proc.stdout:
            if line.strip():
                block.append(line.rstrip("\n"))
            elif block:
                blocks.put(block)
                block = []

    threading.Thread(target=reader, daemon=True).start()

    def wait_block(pred: Callable[[dict[int, list[str]]], bool], timeout_s: float) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                if pred(_rows(blocks.get(timeout=0.2))):
                    return
            except queue.Empty:
                pass
        raise AssertionError("no such table printed in time")

    try:
        wait_block(lambda r: sorted(r) == [1, 2, 3] and all(v[1] == "yes" for v in r.values()),
                   10.0)
        members.drop(3)
        wait_block(lambda r: r.get(3, [None, None])[1] == "GONE" and r[1][1] == "yes", 5.0)
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)            # a guard: at CI load zenoh's close took > 5 s once
        err = proc.stderr.read()
        assert proc.returncode == 0 and "Traceback" not in err, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
        members.close()
        proc.stdout.close()
        proc.stderr.close()


def test_monitor_no_member_and_bad_endpoint_exit_codes(endpoint: str, capsys) -> None:
    pytest.importorskip("zenoh")
    from gcs_tools import fleet_monitor

    none = subprocess.Popen(_monitor("--fleet", "empty", "--once", "--duration", "0.3",
                                     "--zenoh-connect", endpoint), env=ENV, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    bad = subprocess.Popen(_monitor("--once", "--zenoh-connect", "nonsense"), env=ENV, text=True,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        out, _ = none.communicate(timeout=20)
        _, err = bad.communicate(timeout=20)
    finally:
        for p in (none, bad):
            if p.poll() is None:
                p.kill()
                p.wait(timeout=5)
    assert none.returncode == 1 and "no member seen" in out
    assert bad.returncode == 2 and err.startswith("fleet_monitor: cannot open a zenoh session")
    assert "Traceback" not in err and ".rs:" not in err
    for args in (["--zenoh-listen", "tcp/8.8.8.8:1"], ["--zenoh-config", "/nonexistent/z.json5"],
                 ["--fleet", "a/b"], ["--interval", "0"]):
        assert fleet_monitor.run(["--once", *args]) == 2, args
        err = capsys.readouterr().err
        assert err.startswith("fleet_monitor: ") and ".rs:" not in err, (args, err)
