"""The stack's frame helpers: quaternions, Euler angles, angle wrapping and the ISA atmosphere.

One module for the whole stack (the world, ``vehicles/``, keeps its own copies: the stack must
not share code with the plant it is tested against). Small, fast helpers on plain Python floats
(tuples).

Quaternions are Hamilton ``(w, x, y, z)`` rotating FRD body vectors into NED
(``v_ned = q * v_frd * q^-1``), as in PX4's ``matrix::Quatf``. Everything here works on tuples
of floats because per-tick numpy calls on 3- and 4-vectors cost microseconds each (``np.cross``
~16 us); a hand-written float expression costs well under one.

Convert a numpy array once with ``arr.tolist()`` (fast, yields Python floats) and back with
``np.array(...)`` when building a topic.
"""

from __future__ import annotations

import math

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]

_sqrt = math.sqrt
_sin = math.sin
_cos = math.cos
_atan2 = math.atan2
_asin = math.asin

IDENTITY: Quat = (1.0, 0.0, 0.0, 0.0)


def mul(a: Quat, b: Quat) -> Quat:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def conj(q: Quat) -> Quat:
    """Conjugate = inverse of a unit quaternion."""
    return (q[0], -q[1], -q[2], -q[3])


def normalize(q: Quat) -> Quat:
    """``q / |q|``; the identity for a zero quaternion."""
    w, x, y, z = q
    n = _sqrt(w * w + x * x + y * y + z * z)
    if n < 1e-12:
        return IDENTITY
    inv = 1.0 / n
    return (w * inv, x * inv, y * inv, z * inv)


def canonical(q: Quat) -> Quat:
    """The representative with ``w >= 0`` (``q`` and ``-q`` are the same rotation), as PX4's
    ``Quaternion::canonical``: ties at ``w == 0`` are broken by the first non-zero component."""
    w, x, y, z = q
    if w < 0.0 or (w == 0.0 and (x < 0.0 or (x == 0.0 and (y < 0.0 or (y == 0.0 and z < 0.0))))):
        return (-w, -x, -y, -z)
    return q


def rotate(q: Quat, v: Vec3) -> Vec3:
    """``R(q) v``: a body (FRD) vector expressed in NED."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 (q_vec x v); v' = v + w t + q_vec x t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + y * tz - z * ty,
            vy + w * ty + z * tx - x * tz,
            vz + w * tz + x * ty - y * tx)


def rotate_inv(q: Quat, v: Vec3) -> Vec3:
    """``R(q)^T v``: a NED vector expressed in body FRD."""
    return rotate((q[0], -q[1], -q[2], -q[3]), v)


def dcm_z(q: Quat) -> Vec3:
    """Third column of ``R(q)``: the body z axis (FRD down) expressed in NED."""
    w, x, y, z = q
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


def ned_z_in_body(q: Quat) -> Vec3:
    """Third row of ``R(q)`` = ``R^T e_z``: the NED down axis expressed in body FRD."""
    w, x, y, z = q
    return (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))


def to_dcm(q: Quat) -> tuple[Vec3, Vec3, Vec3]:
    """Rotation matrix ``R(q)`` (rows) with ``v_ned = R v_frd``."""
    w, x, y, z = q
    return ((1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)),
            (2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)),
            (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)))


def from_dcm(r: tuple[Vec3, Vec3, Vec3]) -> Quat:
    """Quaternion of a rotation matrix (rows), Shepperd's method as PX4's ``Quaternion(Dcm)``;
    returned with ``w >= 0``."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r
    t = r00 + r11 + r22
    if t > 0.0:
        s = _sqrt(1.0 + t)
        h = 0.5 / s
        q = (0.5 * s, (r21 - r12) * h, (r02 - r20) * h, (r10 - r01) * h)
    elif r00 > r11 and r00 > r22:
        s = _sqrt(1.0 + r00 - r11 - r22)
        h = 0.5 / s
        q = ((r21 - r12) * h, 0.5 * s, (r10 + r01) * h, (r02 + r20) * h)
    elif r11 > r22:
        s = _sqrt(1.0 - r00 + r11 - r22)
        h = 0.5 / s
        q = ((r02 - r20) * h, (r10 + r01) * h, 0.5 * s, (r21 + r12) * h)
    else:
        s = _sqrt(1.0 - r00 - r11 + r22)
        h = 0.5 / s
        q = ((r10 - r01) * h, (r02 + r20) * h, (r21 + r12) * h, 0.5 * s)
    return canonical(normalize(q))


def from_euler(roll: float, pitch: float, yaw: float) -> Quat:
    """ZYX (yaw, then pitch, then roll) Euler angles in rad -> quaternion."""
    cr, sr = _cos(0.5 * roll), _sin(0.5 * roll)
    cp, sp = _cos(0.5 * pitch), _sin(0.5 * pitch)
    cy, sy = _cos(0.5 * yaw), _sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def to_euler(q: Quat) -> Vec3:
    """Quaternion -> ZYX Euler (roll, pitch, yaw) in rad."""
    w, x, y, z = q
    roll = _atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = _asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    yaw = _atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


def yaw_of(q: Quat) -> float:
    """ZYX yaw (heading) of ``q`` in rad, in (-pi, pi]."""
    w, x, y, z = q
    return _atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def tilt_of(q: Quat) -> float:
    """Angle between body z and NED down in rad: ``acos(R_33)``."""
    w, x, y, z = q
    c = 1.0 - 2.0 * (x * x + y * y)
    return math.acos(1.0 if c > 1.0 else (-1.0 if c < -1.0 else c))


def from_rotvec(rx: float, ry: float, rz: float) -> Quat:
    """Exponential map: rotation vector (axis * angle, rad) -> quaternion."""
    a = _sqrt(rx * rx + ry * ry + rz * rz)
    if a < 1e-9:
        return normalize((1.0, 0.5 * rx, 0.5 * ry, 0.5 * rz))
    s = _sin(0.5 * a) / a
    return (_cos(0.5 * a), rx * s, ry * s, rz * s)


def from_two_vectors(src: Vec3, dst: Vec3) -> Quat:
    """Shortest rotation taking direction ``src`` to ``dst`` (PX4 ``Quaternion(src, dst)``):
    half-way quaternion ``(src.dst + |src||dst|, src x dst)`` normalised; for opposite vectors a
    180 deg turn about an axis perpendicular to ``src``."""
    sx, sy, sz = src
    dx, dy, dz = dst
    cx = sy * dz - sz * dy
    cy = sz * dx - sx * dz
    cz = sx * dy - sy * dx
    dot = sx * dx + sy * dy + sz * dz
    if cx * cx + cy * cy + cz * cz < 1e-10 and dot < 0.0:
        ax, ay, az = abs(sx), abs(sy), abs(sz)
        if ax < ay:
            px, py, pz = (1.0, 0.0, 0.0) if ax < az else (0.0, 0.0, 1.0)
        else:
            px, py, pz = (0.0, 1.0, 0.0) if ay < az else (0.0, 0.0, 1.0)
        return normalize((0.0, sy * pz - sz * py, sz * px - sx * pz, sx * py - sy * px))
    w = dot + _sqrt((sx * sx + sy * sy + sz * sz) * (dx * dx + dy * dy + dz * dz))
    return normalize((w, cx, cy, cz))


def from_body_z_and_yaw(bx: float, by: float, bz: float, yaw: float) -> Quat:
    """Attitude whose body z axis points along NED direction ``(bx, by, bz)`` (need not be unit)
    with heading ``yaw`` (PX4 ``ControlMath::bodyzToAttitude``)::

        y_C = (-sin yaw, cos yaw, 0);  x_B = y_C x z_B (negated if inverted);  y_B = z_B x x_B
        R = [x_B y_B z_B]
    """
    n2 = bx * bx + by * by + bz * bz
    if n2 < 1e-12:
        bx, by, bz, n2 = 0.0, 0.0, 1.0, 1.0
    inv = 1.0 / _sqrt(n2)
    bx *= inv
    by *= inv
    bz *= inv
    ycx, ycy = -_sin(yaw), _cos(yaw)
    # x_B = y_C x z_B with y_C = (ycx, ycy, 0)
    xx = ycy * bz
    xy = -ycx * bz
    xz = ycx * by - ycy * bx
    if bz < 0.0:          # keep the nose forward while inverted
        xx, xy, xz = -xx, -xy, -xz
    if abs(bz) < 1e-6:    # thrust in the horizontal plane: heading undefined
        xx, xy, xz = 0.0, 0.0, 1.0
    n = _sqrt(xx * xx + xy * xy + xz * xz)
    xx, xy, xz = xx / n, xy / n, xz / n
    # y_B = z_B x x_B
    yx = by * xz - bz * xy
    yy = bz * xx - bx * xz
    yz = bx * xy - by * xx
    return from_dcm(((xx, yx, bx), (xy, yy, by), (xz, yz, bz)))


def wrap_pi(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


# ISA troposphere (ICAO Doc 7488 / US Standard Atmosphere 1976), valid below 11 km.
ISA_P0_PA = 101325.0          #: sea-level pressure, Pa
ISA_T0_K = 288.15             #: sea-level temperature, K
ISA_LAPSE_K_M = 0.0065        #: temperature lapse rate, K/m
ISA_R_AIR_J_KG_K = 287.05287  #: specific gas constant of dry air, J/(kg K)
ISA_G0_M_S2 = 9.80665         #: standard gravity used by the ISA definition, m/s^2
_ISA_EXP = ISA_G0_M_S2 / (ISA_R_AIR_J_KG_K * ISA_LAPSE_K_M)  # 5.25588


def isa_pressure_pa(alt_amsl_m: float) -> float:
    """ISA static pressure at geopotential altitude h: p = p0 (1 - L h / T0)^(g0 / (R L))."""
    return ISA_P0_PA * (1.0 - ISA_LAPSE_K_M * alt_amsl_m / ISA_T0_K) ** _ISA_EXP


def isa_altitude_m(pressure_pa: float) -> float:
    """Inverse of :func:`isa_pressure_pa`: h = T0 / L (1 - (p / p0)^(R L / g0)), m AMSL."""
    return ISA_T0_K / ISA_LAPSE_K_M * (1.0 - (pressure_pa / ISA_P0_PA) ** (1.0 / _ISA_EXP))


def isa_height_per_pa(pressure_pa: float) -> float:
    """|dh/dp| = 1 / (rho g0) of the ISA at that pressure, m/Pa (to turn Pa noise into metres)."""
    h = isa_altitude_m(pressure_pa)
    temp_k = ISA_T0_K - ISA_LAPSE_K_M * h
    rho = pressure_pa / (ISA_R_AIR_J_KG_K * temp_k)
    return 1.0 / (rho * ISA_G0_M_S2)
