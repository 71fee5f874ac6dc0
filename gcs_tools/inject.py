"""``python -m gcs_tools.inject``: fault injection, MAV_CMD_INJECT_FAILURE (PX4 SITL's failure
command; what MAVSDK's Failure plugin sends) with ftcstack's documented extension for magnitudes.

    python -m gcs_tools.inject --type off --instance 3                 # motor 3 stops
    python -m gcs_tools.inject --type wrong --instance 2 --value 0.6   # motor 2 at 60 % effectiveness
    python -m gcs_tools.inject --type wrong --instance 2 --value 0.5 --prop   # propeller damage
    python -m gcs_tools.inject --type stuck --instance 4 [--value 0.4]  # ESC holds (that) duty
    python -m gcs_tools.inject --type intermittent --instance 1 --value 1.0 --duty-cycle 0.3
    python -m gcs_tools.inject --unit gyro --type wrong --vector 0,0,0.05   # gyro bias step rad/s
    python -m gcs_tools.inject --unit accel --type garbage --value 20  # accel noise x 20
    python -m gcs_tools.inject --unit baro --type wrong --value 200    # baro bias +200 Pa
    python -m gcs_tools.inject --unit gps --type off                   # GPS loss (no fixes)
    python -m gcs_tools.inject --unit mag --type stuck                 # mag repeats its last sample
    python -m gcs_tools.inject --clear [--unit gyro]                   # type OK: clear (all motors)

param1 = unit (FAILURE_UNIT: motor = 101 by default), param2 = type (FAILURE_TYPE: ok 0, off 1,
stuck 2, garbage 3, wrong 4, slow 5, delayed 6, intermittent 7), param3 = instance (motor
number, 0 = all; sensors 0 or 1), param4 = ``--value`` (wrong: motor effectiveness 0..1 or
prop-damage factor with ``--prop``, baro bias Pa, gyro/accel z bias; stuck: motor duty;
garbage: noise multiplier; intermittent: period s), param5 = ``--duty-cycle`` (intermittent) or
1 with ``--prop``, params 5..7 = ``--vector`` (gyro/accel wrong: FRD bias x, y, z). The full
mapping is in docs/MAVLINK.md. The vehicle refuses it unless its parameter SYS_FAILURE_EN is 1
(``python -m gcs_tools.params set SYS_FAILURE_EN 1``).
Exit codes: 0 injected, 1 refused, 2 usage or connection error.
"""

from __future__ import annotations

import argparse
import math
import sys

from gcs_tools.common import (EXIT_OK, M, Refused, UsageError, add_connection_args, open_vehicle,
                              run)

UNITS = {"gyro": M.FAILURE_UNIT_SENSOR_GYRO, "accel": M.FAILURE_UNIT_SENSOR_ACCEL,
         "mag": M.FAILURE_UNIT_SENSOR_MAG, "baro": M.FAILURE_UNIT_SENSOR_BARO,
         "gps": M.FAILURE_UNIT_SENSOR_GPS, "optical_flow": M.FAILURE_UNIT_SENSOR_OPTICAL_FLOW,
         "vio": M.FAILURE_UNIT_SENSOR_VIO, "distance_sensor": M.FAILURE_UNIT_SENSOR_DISTANCE_SENSOR,
         "airspeed": M.FAILURE_UNIT_SENSOR_AIRSPEED, "battery": M.FAILURE_UNIT_SYSTEM_BATTERY,
         "motor": M.FAILURE_UNIT_SYSTEM_MOTOR, "servo": M.FAILURE_UNIT_SYSTEM_SERVO,
         "avoidance": M.FAILURE_UNIT_SYSTEM_AVOIDANCE, "rc_signal": M.FAILURE_UNIT_SYSTEM_RC_SIGNAL,
         "mavlink_signal": M.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL}
TYPES = {"ok": M.FAILURE_TYPE_OK, "off": M.FAILURE_TYPE_OFF, "stuck": M.FAILURE_TYPE_STUCK,
         "garbage": M.FAILURE_TYPE_GARBAGE, "wrong": M.FAILURE_TYPE_WRONG, "slow": M.FAILURE_TYPE_SLOW,
         "delayed": M.FAILURE_TYPE_DELAYED, "intermittent": M.FAILURE_TYPE_INTERMITTENT}
HINT = ("fault injection needs SYS_FAILURE_EN = 1 on the vehicle: "
        "python -m gcs_tools.params set SYS_FAILURE_EN 1")


def _choice(table: dict[str, int], what: str):  # noqa: ANN202
    def parse(text: str) -> int:
        key = text.strip().lower()
        if key in table:
            return table[key]
        if key.isdigit():
            return int(key)
        raise argparse.ArgumentTypeError(f"unknown {what} {text!r}: one of {', '.join(table)} or a number")
    return parse


def inject(v, unit: int, failure_type: int, instance: int, value: float = math.nan,  # noqa: ANN001
           extra: tuple[float, float, float] = (math.nan, math.nan, math.nan)) -> str:
    """Send MAV_CMD_INJECT_FAILURE (param4 = ``value``, params 5..7 = ``extra``); returns the
    vehicle's text. Raises Refused (with the SYS_FAILURE_EN hint when the vehicle says
    injection is disabled)."""
    mark = len(v.statustexts)
    r = v.command(M.MAV_CMD_INJECT_FAILURE, [unit, failure_type, instance, value, *extra])
    if r.accepted:
        v.drain(0.3)                      # the vehicle's confirmation follows the ACK
        return "; ".join(v.texts_since(mark))
    why = r.reason()
    hint = ""
    if r.result == M.MAV_RESULT_DENIED and ("SYS_FAILURE_EN" in why or "disabled" in why.lower()
                                            or not why):
        hint = f" ({HINT})"
    raise Refused(f"failure injection {r.name}" + (f": {why}" if why else "") + hint)


def _vector(text: str) -> tuple[float, float, float]:
    try:
        vals = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--vector {text!r}: expected X,Y,Z numbers") from None
    if len(vals) != 3 or not all(math.isfinite(x) for x in vals):
        raise argparse.ArgumentTypeError(f"--vector {text!r}: expected 3 finite numbers X,Y,Z")
    return vals  # type: ignore[return-value]


def build_params(args: argparse.Namespace) -> tuple[float, tuple[float, float, float]]:
    """(param4, params 5..7) from the options; UsageError on an inconsistent combination."""
    nan = math.nan
    motor = args.unit == M.FAILURE_UNIT_SYSTEM_MOTOR
    t = args.type
    if args.prop and not (motor and t == M.FAILURE_TYPE_WRONG):
        raise UsageError("--prop only goes with --unit motor --type wrong")
    if args.duty_cycle is not None and not (motor and t == M.FAILURE_TYPE_INTERMITTENT):
        raise UsageError("--duty-cycle only goes with --unit motor --type intermittent")
    if args.vector is not None and (motor or t != M.FAILURE_TYPE_WRONG):
        raise UsageError("--vector only goes with --type wrong on gyro or accel")
    if motor and t == M.FAILURE_TYPE_WRONG and not (0.0 <= args.value <= 1.0):
        raise UsageError("--type wrong on a motor needs --value in [0, 1] (the remaining "
                         "effectiveness, or the prop-damage factor with --prop)")
    if motor and t == M.FAILURE_TYPE_STUCK and math.isfinite(args.value) and not 0.0 <= args.value <= 1.0:
        raise UsageError("--type stuck: --value (duty) must be in [0, 1]")
    if args.duty_cycle is not None and not 0.0 < args.duty_cycle < 1.0:
        raise UsageError("--duty-cycle must be in (0, 1)")
    extra = (nan, nan, nan)
    if args.prop:
        extra = (1.0, nan, nan)
    elif args.duty_cycle is not None:
        extra = (args.duty_cycle, nan, nan)
    elif args.vector is not None:
        extra = args.vector
    return args.value, extra


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m gcs_tools.inject", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=__doc__.split("\n\n", 2)[2])
    add_connection_args(p)
    p.add_argument("--unit", type=_choice(UNITS, "unit"), default=M.FAILURE_UNIT_SYSTEM_MOTOR,
                   help="failure unit name or FAILURE_UNIT number (default motor = 101)")
    p.add_argument("--type", type=_choice(TYPES, "type"), default=M.FAILURE_TYPE_OFF,
                   help="ok (clear), off, stuck, wrong (see --value), garbage, slow, delayed, "
                        "intermittent, or a FAILURE_TYPE number (default off)")
    p.add_argument("--clear", action="store_true",
                   help="clear the unit's faults (type ok; motors: --instance, default 0 = all)")
    p.add_argument("--instance", type=int, default=None,
                   help="unit instance: motor number 1..N, 0 = all (default 1; --clear: 0); sensors 0 or 1")
    p.add_argument("--value", type=float, default=math.nan,
                   help="param4: wrong: motor effectiveness 0..1 (prop-damage factor with --prop), "
                        "baro bias Pa, gyro/accel z bias; stuck: duty; garbage: noise multiplier; "
                        "intermittent: period s")
    p.add_argument("--prop", action="store_true", help="motor wrong: propeller damage (param5 = 1)")
    p.add_argument("--duty-cycle", type=float, default=None,
                   help="motor intermittent: fraction of each period off (param5, default 0.5)")
    p.add_argument("--vector", type=_vector, default=None, metavar="X,Y,Z",
                   help="gyro/accel wrong: FRD bias step (params 5..7; rad/s or m/s^2)")
    args = p.parse_args(argv)
    if args.clear:
        args.type = M.FAILURE_TYPE_OK
    if args.instance is None:
        args.instance = 0 if args.type == M.FAILURE_TYPE_OK else 1
    if args.instance < 0:
        raise UsageError(f"--instance must be >= 0, got {args.instance}")
    value, extra = build_params(args)
    v = open_vehicle(args, echo_statustext=False)
    try:
        text = inject(v, args.unit, args.type, args.instance, value, extra)
        print(text or "failure injection accepted")
        return EXIT_OK
    finally:
        v.close()


if __name__ == "__main__":
    sys.exit(run(main, prog="gcs_tools.inject"))
