"""MAVProxy (pip ``mavproxy``), scripted through its stdin, against a real ``ftcstack launch``
vehicle in real time (--speedup 1).

MAVProxy has no "wait for the vehicle" command and ``--cmd`` runs before the first HEARTBEAT,
so the test starts it with PYTHONUNBUFFERED=1, reads its output in a thread and writes each
command once the output it depends on has been printed. Closing stdin (EOF) makes it exit.

MAVProxy 1.8.75's own ``mode NAME`` (and bare ``NAME``) command cannot switch a PX4 vehicle:
its mode module passes pymavlink's ``px4_map`` tuple to ``set_mode``, which packs it into
COMMAND_LONG.param1 and fails with "required argument is not a float" before anything is sent.
Mode changes are therefore sent with MAVProxy's ``long DO_SET_MODE <base> <main> <sub>``, the
same COMMAND_LONG a fixed MAVProxy (and QGC, MAVSDK) sends; ``mode`` without an argument lists
the PX4 modes.
"""

from __future__ import annotations

import pytest
import yaml

from ftcstack.params import PARAMS
from support.mavproxy import MavProxy

import MAVProxy  # noqa: E402,F401  (installed by the test extra: a missing client fails, never skips)

pytestmark = pytest.mark.interop


def test_mavproxy_detect_params_arm_mode_disarm(vehicles, free_port, tmp_path) -> None:
    port = free_port()
    v = vehicles(links=[f"udpout:127.0.0.1:{port}"], speedup=1.0)
    mp = MavProxy(f"udpin:127.0.0.1:{port}", tmp_path)
    try:
        # detection and the decoded PX4 mode (Hold = AUTO/LOITER, shown as LOITER)
        t_detect, m = mp.expect(r"Detected vehicle (\d+):(\d+) on link", 20)
        assert (int(m.group(1)), int(m.group(2))) == (v.sysid, 1)
        mp.expect(r"Mode LOITER", 5)

        # full parameter list: FTP is NAKed at once, PARAM_REQUEST_LIST fallback
        t_params, m = mp.expect(r"Received (\d+) parameters", 10)
        assert int(m.group(1)) == len(PARAMS)
        download_s = t_params - t_detect
        print(f"\nMAVProxy: {len(PARAMS)} parameters {download_s:.2f} s after detection "
              f"(real time, so vehicle clock = wall clock)")
        assert download_s < 5.0

        # param show / set / read back from the vehicle: float and (PX4 bytewise) int
        mp.send("param show MPC_XY_CRUISE")
        mp.expect(r"MPC_XY_CRUISE\s+5(\.0+)?\b")
        mp.send("param set MPC_XY_CRUISE 7.5")
        mp.poll("param fetch MPC_XY_CRUISE", r"MPC_XY_CRUISE = 7\.50*\b")
        mp.send("param show GF_ACTION")
        mp.expect(r"GF_ACTION\s+1\b")
        mp.send("param set GF_ACTION 2")
        mp.poll("param fetch GF_ACTION", r"GF_ACTION = 2\b")
        # out of range: refused with a STATUSTEXT, the old value echoed (MAVProxy gives up)
        mp.send("param set MPC_XY_CRUISE 50")
        mp.expect(r"Param set refused: MPC_XY_CRUISE")
        mp.expect(r"Failed to set MPC_XY_CRUISE to 50.*7\.5", 15)
        mp.poll("param fetch MPC_XY_CRUISE", r"MPC_XY_CRUISE = 7\.50*\b")
        saved = yaml.safe_load(v.params_path.read_text())
        assert saved["MPC_XY_CRUISE"] == pytest.approx(7.5) and saved["GF_ACTION"] == 2

        # mode list (PX4 modes from pymavlink's px4_map)
        mp.send("mode")
        _, m = mp.expect(r"Available modes:\s+(.*)")
        assert {"POSCTL", "LOITER", "MISSION", "RTL", "LAND", "OFFBOARD"} <= \
            {s.strip() for s in m.group(1).split(",")}

        # arm throttle: ACK and the HEARTBEAT armed bit
        mp.send("arm throttle")
        mp.expect(r"COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
        mp.expect(r"^ARMED$|\bARMED\b")

        # mode changes (DO_SET_MODE, PX4 main/sub), decoded back from the HEARTBEAT
        mp.send("long DO_SET_MODE 1 3 0")                  # POSCTL
        mp.expect(r"COMMAND_ACK: DO_SET_MODE: ACCEPTED")
        mp.expect(r"Mode POSCTL")
        mp.send("long DO_SET_MODE 1 4 3")                  # AUTO.LOITER (Hold)
        mp.expect(r"COMMAND_ACK: DO_SET_MODE: ACCEPTED")
        mp.expect(r"Mode LOITER")
        mp.send("long DO_SET_MODE 1 9 0")                  # no such PX4 main mode
        mp.expect(r"COMMAND_ACK: DO_SET_MODE: (DENIED|UNSUPPORTED)")

        # disarm (MAVProxy sends it to component 0)
        mp.send("disarm")
        mp.expect(r"COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
        mp.expect(r"DISARMED")
        text = mp.text()
        assert "fence breach" not in text.lower()
        assert "Traceback" not in text
    finally:
        rc = mp.close()
    assert rc is not None
