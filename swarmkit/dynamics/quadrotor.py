"""Quadrotor rigid-body dynamics with motor lag and a body-rate PID (thesis section 3.3).

The policy commands collective thrust and body rates (section 4.2.2); a PID turns them
into rotor speed commands and RK4 integrates eqs. 3.5-3.14. Defaults are Table 5.1.

Reading of Table 5.1: it lists omega_max = 1000 rad/s, but four rotors at that speed give
4 c_f 1000^2 = 6.24 N < m g = 7.16 N, so it cannot be the rotor speed limit of a vehicle
that hovers. Here the rotor speed limit follows from the thrust limit,
sqrt(f_max / c_f) = 1476 rad/s (``rotor_speed_max: null``); the table's 1000 is not applied.

Drag randomization: the thesis draws k ~ N(0, k_table) per episode, which read literally
gives negative drag half the time. Here k ~ N(drag_mean_scale k_table,
drag_std_scale k_table) clipped at 0, by default mean = table value, std = half of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numba as nb
import numpy as np

from swarmkit.core.dynamics import Dynamics, yaw_of
from swarmkit.core.errors import ParamError, require
from swarmkit.core.registry import DYNAMICS
from swarmkit.dynamics.base import rotation_matrices, yaw_quaternion

# State layout: the common 13 entries, then the model's own. Rotors 1..4 are front-left,
# front-right, rear-right, rear-left (x forward, y left), as eq. 3.12 implies.
ROTOR_SPEEDS = slice(13, 17)  # Omega, rotor speeds, rad/s
RATE_INTEGRAL = slice(17, 20)  # PID integral of the body-rate error, rad
RATE_PREVIOUS = slice(20, 23)  # body rates at the previous PID sample, rad/s
PHYSICS_DIM = 17  # entries integrated by RK4
STATE_DIM = 23

# Indices into the packed constant arrays handed to the kernels.
_MASS, _GRAVITY, _JX, _JY, _JZ, _ARM, _KAPPA, _CF, _FMIN, _FMAX, _KMOT, _WMIN, _WMAX = range(13)
_N_PHYS = 13
_KP, _KI, _KD, _IMAX = 0, 3, 6, 9
_N_CTRL = 10


@dataclass
class QuadrotorParams:
    """Quadrotor parameters; defaults from thesis Table 5.1 unless noted."""

    mass: float = 0.73  # kg, m of eq. 3.6
    arm_length: float = 0.34  # m, centre to rotor axis, l of eq. 3.12 (rotors on the diagonals)
    f_min: float = 0.0  # N, lowest thrust of one rotor (eq. 3.10)
    f_max: float = 3.4  # N, highest thrust of one rotor (eq. 3.10)
    inertia: tuple[float, float, float] = (0.008, 0.008, 0.012)  # kg m^2, diag(J) of eq. 3.8
    kappa: float = 0.016  # m, yaw torque per newton of rotor thrust (eq. 3.12)
    c_f: float = 1.56e-6  # N s^2/rad^2, rotor thrust coefficient (eq. 3.10)
    drag: tuple[float, float, float] = (0.13, 0.14, 0.21)  # N s/m, body k_x, k_y, k_z (eq. 3.14)
    drag_mean_scale: float = 1.0  # -, mean of the per-episode drag draw, relative to `drag`
    drag_std_scale: float = 0.5  # -, std of the per-episode drag draw, relative to `drag`
    gravity: float = 9.81  # m/s^2, magnitude of g (eq. 3.6)
    motor_time_constant: float = 0.033  # s, k_mot of eq. 3.9
    rotor_speed_max: float | None = None  # rad/s, rotor speed limit; null: sqrt(f_max / c_f)
    substeps: int = 2  # -, RK4 steps (and PID samples) per control step
    body_rate_max: tuple[float, float, float] = (6.0, 6.0, 3.0)  # rad/s, body rate at action +-1
    rate_kp: tuple[float, float, float] = (40.0, 40.0, 25.0)  # 1/s, angular accel. per rate error
    rate_ki: tuple[float, float, float] = (1.0, 1.0, 1.0)  # 1/s^2, angular accel. per rate integral
    rate_kd: tuple[float, float, float] = (1.0, 1.0, 0.6)  # -, angular accel. per rate change rate
    rate_integral_max: float = 0.3  # rad, bound on each PID integral (anti-windup)
    attitude_gain: float = 8.0  # 1/s, body rate per rad of attitude error (acceleration_to_action)
    tilt_max: float = 0.8  # rad, largest tilt acceleration_to_action asks for

    def __post_init__(self) -> None:
        require(self.mass > 0.0, "mass", self.mass, "must be positive (kg)")
        require(self.arm_length > 0.0, "arm_length", self.arm_length, "must be positive (m)")
        require(self.f_min >= 0.0, "f_min", self.f_min, "must be >= 0 (N)")
        require(self.f_max > self.f_min, "f_max", self.f_max, "must exceed f_min (N)")
        require(
            all(j > 0.0 for j in self.inertia),
            "inertia",
            self.inertia,
            "must be three positive values (kg m^2)",
        )
        require(self.kappa > 0.0, "kappa", self.kappa, "must be positive (m)")
        require(self.c_f > 0.0, "c_f", self.c_f, "must be positive (N s^2/rad^2)")
        require(
            all(k >= 0.0 for k in self.drag), "drag", self.drag, "must be three values >= 0 (N s/m)"
        )
        require(
            self.drag_mean_scale >= 0.0, "drag_mean_scale", self.drag_mean_scale, "must be >= 0"
        )
        require(self.drag_std_scale >= 0.0, "drag_std_scale", self.drag_std_scale, "must be >= 0")
        require(self.gravity >= 0.0, "gravity", self.gravity, "must be >= 0 (m/s^2)")
        require(
            self.motor_time_constant > 0.0,
            "motor_time_constant",
            self.motor_time_constant,
            "must be positive (s)",
        )
        require(self.substeps >= 1, "substeps", self.substeps, "must be an integer >= 1")
        require(
            all(w > 0.0 for w in self.body_rate_max),
            "body_rate_max",
            self.body_rate_max,
            "must be three positive values (rad/s)",
        )
        for name in ("rate_kp", "rate_ki", "rate_kd"):
            gains = getattr(self, name)
            require(all(g >= 0.0 for g in gains), name, gains, "must be three values >= 0")
        require(
            self.rate_integral_max >= 0.0,
            "rate_integral_max",
            self.rate_integral_max,
            "must be >= 0 (rad)",
        )
        require(
            self.attitude_gain > 0.0, "attitude_gain", self.attitude_gain, "must be positive (1/s)"
        )
        require(
            0.0 < self.tilt_max < 0.5 * math.pi,
            "tilt_max",
            self.tilt_max,
            "must lie in (0, pi/2) (rad)",
        )
        hover = self.mass * self.gravity / 4.0
        require(
            self.f_min <= hover < self.f_max,
            "f_max",
            self.f_max,
            f"one rotor must carry a quarter of m g = {hover:.3f} N within [f_min, f_max)",
        )
        if self.rotor_speed_max is not None:
            need = math.sqrt(hover / self.c_f)
            require(
                self.rotor_speed_max > need,
                "rotor_speed_max",
                self.rotor_speed_max,
                f"must exceed the hover rotor speed sqrt(m g / (4 c_f)) = {need:.1f} rad/s "
                "(null derives it from f_max)",
            )

    @property
    def rotor_speed_limit(self) -> float:
        """The rotor speed limit actually applied, rad/s."""
        if self.rotor_speed_max is None:
            return math.sqrt(self.f_max / self.c_f)
        return float(self.rotor_speed_max)

    @property
    def hover_rotor_speed(self) -> float:
        """Rotor speed at which four rotors carry m g, rad/s."""
        return math.sqrt(self.mass * self.gravity / (4.0 * self.c_f))


def allocation_matrix(params: QuadrotorParams) -> np.ndarray:
    """A with [collective thrust, tau_x, tau_y, tau_z] = A f, rotor thrusts f (eqs. 3.11, 3.12)."""
    d = params.arm_length / math.sqrt(2.0)
    k = params.kappa
    return np.array(
        [
            [1.0, 1.0, 1.0, 1.0],
            [d, -d, -d, d],
            [-d, -d, d, d],
            [k, -k, k, -k],
        ]
    )


def allocation_inverse(params: QuadrotorParams) -> np.ndarray:
    """A^-1, rotor thrusts from [collective thrust, tau]; the rows of A are orthogonal, so
    A^-1 = A^T (A A^T)^-1 with a diagonal A A^T, and hover splits into exact quarters."""
    a = allocation_matrix(params)
    return np.ascontiguousarray(a.T / np.einsum("ij,ij->i", a, a))


def _physics_constants(params: QuadrotorParams) -> np.ndarray:
    c = np.empty(_N_PHYS)
    c[_MASS] = params.mass
    c[_GRAVITY] = params.gravity
    c[_JX], c[_JY], c[_JZ] = params.inertia
    c[_ARM] = params.arm_length / math.sqrt(2.0)
    c[_KAPPA] = params.kappa
    c[_CF] = params.c_f
    c[_FMIN] = params.f_min
    c[_FMAX] = params.f_max
    c[_KMOT] = params.motor_time_constant
    c[_WMIN] = math.sqrt(params.f_min / params.c_f)
    c[_WMAX] = params.rotor_speed_limit
    return c


def _control_constants(params: QuadrotorParams) -> np.ndarray:
    c = np.empty(_N_CTRL)
    c[_KP : _KP + 3] = params.rate_kp
    c[_KI : _KI + 3] = params.rate_ki
    c[_KD : _KD + 3] = params.rate_kd
    c[_IMAX] = params.rate_integral_max
    return c


# -- kernels ----------------------------------------------------------------------------
# The kernels hold an agent's state in tuples of scalars, not in scratch arrays: tuples
# live in registers, so one agent's substep is straight-line scalar code, and a loop of
# it over agents is one LLVM vectorizes, several agents per SIMD instruction. LLVM does
# that only for an innermost loop over unit-stride memory whose accesses it can prove
# independent, so the step kernel copies a chunk of agents into one flat buffer with
# one row of _CHUNK lanes per state entry (rows a compile-time constant apart), and the
# chunk takes each substep together. The NumPy error model drops the zero check (and
# its branch) on every division; the divisors are validated constants and |q|, which
# stays near 1. Constants arrive as tuples so that no load in the loop can alias a store.
# Every operation is the scalar one in the same order: results are bit-for-bit those of
# one agent at a time.

_CHUNK = 64  # agents per parallel work item; their buffer (30 rows, 15 KB) stays in L1
_ACTION_ROW = STATE_DIM  # buffer rows 23..26: the action
_DRAG_ROW = STATE_DIM + 4  # buffer rows 27..29: the drag coefficients
_BUFFER_ROWS = STATE_DIM + 7


@nb.njit(inline="always")
def _rotation(qw, qx, qy, qz):
    """R(q), body -> world, of a unit quaternion as a row-major 9-tuple
    (:func:`swarmkit.dynamics.base.rotation_matrices`)."""
    return (
        1.0 - 2.0 * (qy * qy + qz * qz),
        2.0 * (qx * qy - qw * qz),
        2.0 * (qx * qz + qw * qy),
        2.0 * (qx * qy + qw * qz),
        1.0 - 2.0 * (qx * qx + qz * qz),
        2.0 * (qy * qz - qw * qx),
        2.0 * (qx * qz - qw * qy),
        2.0 * (qy * qz + qw * qx),
        1.0 - 2.0 * (qx * qx + qy * qy),
    )


@nb.njit(inline="always", error_model="numpy")
def _derivative(x, u, kx, ky, kz, c):
    """Time derivative (17-tuple) of the physical entries ``x`` (17-tuple), eqs. 3.5-3.14.

    ``u`` are rotor speed commands (4-tuple, rad/s), held constant; (kx, ky, kz) the drag.
    """
    vx, vy, vz = x[3], x[4], x[5]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    wx, wy, wz = x[10], x[11], x[12]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(qw, qx, qy, qz)

    cf, fmin, fmax = c[_CF], c[_FMIN], c[_FMAX]
    f1 = min(max(cf * x[13] * x[13], fmin), fmax)  # eq. 3.10
    f2 = min(max(cf * x[14] * x[14], fmin), fmax)
    f3 = min(max(cf * x[15] * x[15], fmin), fmax)
    f4 = min(max(cf * x[16] * x[16], fmin), fmax)

    # eqs. 3.13, 3.14: linear drag on the body-frame velocity
    fdx = -kx * (r00 * vx + r10 * vy + r20 * vz)
    fdy = -ky * (r01 * vx + r11 * vy + r21 * vz)
    fdz = -kz * (r02 * vx + r12 * vy + r22 * vz)
    fz = f1 + f2 + f3 + f4 + fdz  # eq. 3.11 plus drag, body frame

    inv_m = 1.0 / c[_MASS]
    d, kappa = c[_ARM], c[_KAPPA]
    tx = d * (f1 - f2 - f3 + f4)  # eq. 3.12
    ty = d * (-f1 - f2 + f3 + f4)
    tz = kappa * (f1 - f2 + f3 - f4)
    jx, jy, jz = c[_JX], c[_JY], c[_JZ]
    inv_k = 1.0 / c[_KMOT]
    return (
        vx,  # eq. 3.5
        vy,
        vz,
        (r00 * fdx + r01 * fdy + r02 * fz) * inv_m,  # eq. 3.6
        (r10 * fdx + r11 * fdy + r12 * fz) * inv_m,
        (r20 * fdx + r21 * fdy + r22 * fz) * inv_m - c[_GRAVITY],
        0.5 * (-qx * wx - qy * wy - qz * wz),  # eq. 3.7, q (x) [0, omega]
        0.5 * (qw * wx + qy * wz - qz * wy),
        0.5 * (qw * wy - qx * wz + qz * wx),
        0.5 * (qw * wz + qx * wy - qy * wx),
        (tx - (wy * jz * wz - wz * jy * wy)) / jx,  # eq. 3.8
        (ty - (wz * jx * wx - wx * jz * wz)) / jy,
        (tz - (wx * jy * wy - wy * jx * wx)) / jz,
        (u[0] - x[13]) * inv_k,  # eq. 3.9
        (u[1] - x[14]) * inv_k,
        (u[2] - x[15]) * inv_k,
        (u[3] - x[16]) * inv_k,
    )


@nb.njit(inline="always")
def _axpy(x, a, k):
    """x + a k for 17-tuples (an RK4 stage's argument)."""
    return (
        x[0] + a * k[0],
        x[1] + a * k[1],
        x[2] + a * k[2],
        x[3] + a * k[3],
        x[4] + a * k[4],
        x[5] + a * k[5],
        x[6] + a * k[6],
        x[7] + a * k[7],
        x[8] + a * k[8],
        x[9] + a * k[9],
        x[10] + a * k[10],
        x[11] + a * k[11],
        x[12] + a * k[12],
        x[13] + a * k[13],
        x[14] + a * k[14],
        x[15] + a * k[15],
        x[16] + a * k[16],
    )


@nb.njit(inline="always")
def _rk4_sum(x, a, k1, k2, k3, k4):
    """x + a (k1 + 2 k2 + 2 k3 + k4) for 17-tuples."""
    return _axpy(
        x,
        a,
        (
            k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0],
            k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1],
            k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2],
            k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3],
            k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4],
            k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5],
            k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6],
            k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7],
            k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8],
            k1[9] + 2.0 * k2[9] + 2.0 * k3[9] + k4[9],
            k1[10] + 2.0 * k2[10] + 2.0 * k3[10] + k4[10],
            k1[11] + 2.0 * k2[11] + 2.0 * k3[11] + k4[11],
            k1[12] + 2.0 * k2[12] + 2.0 * k3[12] + k4[12],
            k1[13] + 2.0 * k2[13] + 2.0 * k3[13] + k4[13],
            k1[14] + 2.0 * k2[14] + 2.0 * k3[14] + k4[14],
            k1[15] + 2.0 * k2[15] + 2.0 * k3[15] + k4[15],
            k1[16] + 2.0 * k2[16] + 2.0 * k3[16] + k4[16],
        ),
    )


@nb.njit(inline="always")
def _load(state, i):
    """The 17 physical entries of row ``i`` of ``state`` as a tuple."""
    s = state
    return (
        s[i, 0], s[i, 1], s[i, 2], s[i, 3], s[i, 4], s[i, 5], s[i, 6], s[i, 7], s[i, 8],
        s[i, 9], s[i, 10], s[i, 11], s[i, 12], s[i, 13], s[i, 14], s[i, 15], s[i, 16],
    )  # fmt: skip


@nb.njit(inline="always")
def _store(state, i, x):
    """Write the 17-tuple ``x`` into row ``i`` of ``state``; unrolled by hand, since a loop
    over a tuple indexes it at run time (a switch, which stops vectorization)."""
    s = state
    s[i, 0], s[i, 1], s[i, 2], s[i, 3], s[i, 4], s[i, 5] = x[0], x[1], x[2], x[3], x[4], x[5]
    s[i, 6], s[i, 7], s[i, 8], s[i, 9] = x[6], x[7], x[8], x[9]
    s[i, 10], s[i, 11], s[i, 12] = x[10], x[11], x[12]
    s[i, 13], s[i, 14], s[i, 15], s[i, 16] = x[13], x[14], x[15], x[16]


@nb.njit(inline="always")
def _lane(b, row, i):
    """Entry ``row`` of lane ``i`` of a chunk buffer."""
    return b[row * _CHUNK + i]


@nb.njit(inline="always")
def _load_lane(b, i):
    """The 17 physical entries of lane ``i`` of a chunk buffer as a tuple."""
    return (
        _lane(b, 0, i), _lane(b, 1, i), _lane(b, 2, i), _lane(b, 3, i), _lane(b, 4, i),
        _lane(b, 5, i), _lane(b, 6, i), _lane(b, 7, i), _lane(b, 8, i), _lane(b, 9, i),
        _lane(b, 10, i), _lane(b, 11, i), _lane(b, 12, i), _lane(b, 13, i),
        _lane(b, 14, i), _lane(b, 15, i), _lane(b, 16, i),
    )  # fmt: skip


@nb.njit(inline="always")
def _store_lane(b, i, x):
    """Write the 17-tuple ``x`` into lane ``i`` of a chunk buffer (unrolled, as ``_store``)."""
    c = _CHUNK
    b[i], b[c + i], b[2 * c + i], b[3 * c + i] = x[0], x[1], x[2], x[3]
    b[4 * c + i], b[5 * c + i], b[6 * c + i], b[7 * c + i] = x[4], x[5], x[6], x[7]
    b[8 * c + i], b[9 * c + i], b[10 * c + i], b[11 * c + i] = x[8], x[9], x[10], x[11]
    b[12 * c + i], b[13 * c + i], b[14 * c + i] = x[12], x[13], x[14]
    b[15 * c + i], b[16 * c + i] = x[15], x[16]


@nb.njit(inline="always", error_model="numpy")
def _rk4(x, cmd, kx, ky, kz, h, c):
    """One classical RK4 step of size ``h`` from the physical entries ``x`` (17-tuple).

    The rotor commands ``cmd`` (4-tuple) are clipped to the rotor's speed range and held
    over the step. Returns the new 17-tuple.
    """
    wmin, wmax = c[_WMIN], c[_WMAX]
    u = (
        min(max(cmd[0], wmin), wmax),
        min(max(cmd[1], wmin), wmax),
        min(max(cmd[2], wmin), wmax),
        min(max(cmd[3], wmin), wmax),
    )
    k1 = _derivative(x, u, kx, ky, kz, c)
    k2 = _derivative(_axpy(x, 0.5 * h, k1), u, kx, ky, kz, c)
    k3 = _derivative(_axpy(x, 0.5 * h, k2), u, kx, ky, kz, c)
    k4 = _derivative(_axpy(x, h, k3), u, kx, ky, kz, c)
    y = _rk4_sum(x, h / 6.0, k1, k2, k3, k4)
    # RK4 does not keep |q| = 1; renormalize so R(q) stays a rotation.
    norm = math.sqrt(y[6] * y[6] + y[7] * y[7] + y[8] * y[8] + y[9] * y[9])
    return (
        y[0], y[1], y[2], y[3], y[4], y[5], y[6] / norm, y[7] / norm, y[8] / norm,
        y[9] / norm, y[10], y[11], y[12], y[13], y[14], y[15], y[16],
    )  # fmt: skip


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _rk4_kernel(state, cmd, drag, h, c):
    """RK4 on every row of ``state`` with one drag row ``drag`` (3,) shared by all."""
    for i in nb.prange(state.shape[0]):
        u = (cmd[i, 0], cmd[i, 1], cmd[i, 2], cmd[i, 3])
        _store(state, i, _rk4(_load(state, i), u, drag[0], drag[1], drag[2], h, c))


@nb.njit(inline="always", error_model="numpy")
def _pid_axis(integral, previous, rate, rate_cmd, h, g, axis):
    """Angular acceleration (rad/s^2) the PID asks for on one body axis, and its new
    integral; its new previous rate is ``rate``."""
    err = rate_cmd - rate
    imax = g[_IMAX]
    integral = min(max(integral + err * h, -imax), imax)
    # Derivative on the measurement, so a step in the command does not kick the rotors.
    rate_change = (rate - previous) / h
    return g[_KP + axis] * err + g[_KI + axis] * integral - g[_KD + axis] * rate_change, integral


@nb.njit(inline="always", error_model="numpy")
def _yaw_room(base, k, fmin, fmax, lo, hi):
    """Narrow [lo, hi], the yaw torques rotor thrust ``base + k tz`` allows in [fmin, fmax]."""
    if k > 0.0:
        lo = max(lo, (fmin - base) / k)
        hi = min(hi, (fmax - base) / k)
    elif k < 0.0:
        lo = max(lo, (fmax - base) / k)
        hi = min(hi, (fmin - base) / k)
    return lo, hi


@nb.njit(inline="always", error_model="numpy")
def _rate_controller(x, f_coll, wcx, wcy, wcz, h, c, g, a, i0, i1, i2, p0, p1, p2):
    """Body-rate PID: rotor speed commands for a collective thrust and body rates, then
    the PID's new integrals, as one 7-tuple. ``a`` is A^-1 as a row-major 16-tuple;
    (i0, i1, i2) and (p0, p1, p2) the PID's integrals and previous rates.

    Gains are angular accelerations, multiplied by J so they do not change with the inertia.
    """
    wx, wy, wz = x[10], x[11], x[12]
    ax, i0 = _pid_axis(i0, p0, wx, wcx, h, g, 0)
    ay, i1 = _pid_axis(i1, p1, wy, wcy, h, g, 1)
    az, i2 = _pid_axis(i2, p2, wz, wcz, h, g, 2)
    jx, jy, jz = c[_JX], c[_JY], c[_JZ]
    # Feed-forward of the gyroscopic term of eq. 3.8 so the PID only shapes the response.
    tx = jx * ax + (wy * jz * wz - wz * jy * wy)
    ty = jy * ay + (wz * jx * wx - wx * jz * wz)
    tz = jz * az + (wx * jy * wy - wy * jx * wx)
    cf, fmin, fmax = c[_CF], c[_FMIN], c[_FMAX]
    # Yaw has the least authority (kappa << l) and matters least for staying airborne, so
    # the yaw torque is limited to what the rotors can add on top of thrust, roll and pitch;
    # clipping after the full inversion would let a saturated yaw cancel roll and pitch.
    b0 = a[0] * f_coll + a[1] * tx + a[2] * ty
    b1 = a[4] * f_coll + a[5] * tx + a[6] * ty
    b2 = a[8] * f_coll + a[9] * tx + a[10] * ty
    b3 = a[12] * f_coll + a[13] * tx + a[14] * ty
    lo, hi = _yaw_room(b0, a[3], fmin, fmax, -np.inf, np.inf)
    lo, hi = _yaw_room(b1, a[7], fmin, fmax, lo, hi)
    lo, hi = _yaw_room(b2, a[11], fmin, fmax, lo, hi)
    lo, hi = _yaw_room(b3, a[15], fmin, fmax, lo, hi)
    tz = min(max(tz, lo), hi) if lo <= hi else 0.0
    return (  # inverse of eq. 3.10
        math.sqrt(min(max(b0 + a[3] * tz, fmin), fmax) / cf),
        math.sqrt(min(max(b1 + a[7] * tz, fmin), fmax) / cf),
        math.sqrt(min(max(b2 + a[11] * tz, fmin), fmax) / cf),
        math.sqrt(min(max(b3 + a[15] * tz, fmin), fmax) / cf),
        i0,
        i1,
        i2,
    )


@nb.njit(inline="always", error_model="numpy")
def _substep(b, i, h, thrust_scale, rx, ry, rz, c, g, a):
    """One substep (PID sample, then RK4) of lane ``i`` of a chunk buffer, in place."""
    a0 = min(max(_lane(b, _ACTION_ROW, i), -1.0), 1.0)
    f_coll = (a0 + 1.0) * thrust_scale  # section 4.2.2
    wcx = min(max(_lane(b, _ACTION_ROW + 1, i), -1.0), 1.0) * rx
    wcy = min(max(_lane(b, _ACTION_ROW + 2, i), -1.0), 1.0) * ry
    wcz = min(max(_lane(b, _ACTION_ROW + 3, i), -1.0), 1.0) * rz
    x = _load_lane(b, i)
    # Zero-order hold: the PID samples once per substep and holds its command.
    pid = _rate_controller(
        x, f_coll, wcx, wcy, wcz, h, c, g, a,
        _lane(b, 17, i), _lane(b, 18, i), _lane(b, 19, i),
        _lane(b, 20, i), _lane(b, 21, i), _lane(b, 22, i),
    )  # fmt: skip
    k = _CHUNK
    b[17 * k + i], b[18 * k + i], b[19 * k + i] = pid[4], pid[5], pid[6]
    b[20 * k + i], b[21 * k + i], b[22 * k + i] = x[10], x[11], x[12]
    cmd = (pid[0], pid[1], pid[2], pid[3])
    kx = _lane(b, _DRAG_ROW, i)
    ky = _lane(b, _DRAG_ROW + 1, i)
    kz = _lane(b, _DRAG_ROW + 2, i)
    _store_lane(b, i, _rk4(x, cmd, kx, ky, kz, h, c))


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _step_kernel(state, action, drag, dt, substeps, c, g, rate_max, a):
    h = dt / substeps
    thrust_scale = 2.0 * c[_FMAX]  # (a0 + 1) / 2 * 4 f_max
    rx, ry, rz = rate_max[0], rate_max[1], rate_max[2]
    n = state.shape[0]
    for chunk in nb.prange((n + _CHUNK - 1) // _CHUNK):
        start = chunk * _CHUNK
        m = min(_CHUNK, n - start)
        b = np.empty(_BUFFER_ROWS * _CHUNK)
        for i in range(m):
            for j in range(STATE_DIM):
                b[j * _CHUNK + i] = state[start + i, j]
            for j in range(4):
                b[(_ACTION_ROW + j) * _CHUNK + i] = action[start + i, j]
            for j in range(3):
                b[(_DRAG_ROW + j) * _CHUNK + i] = drag[start + i, j]
        for _ in range(substeps):
            for i in range(m):
                _substep(b, i, h, thrust_scale, rx, ry, rz, c, g, a)
        for i in range(m):
            for j in range(STATE_DIM):
                state[start + i, j] = b[j * _CHUNK + i]


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _derivative_kernel(state, cmd, drag, c, out):
    for i in nb.prange(state.shape[0]):
        u = (cmd[i, 0], cmd[i, 1], cmd[i, 2], cmd[i, 3])
        k = _derivative(_load(state, i), u, drag[i, 0], drag[i, 1], drag[i, 2], c)
        _store(out, i, k)


# -- NumPy entry points ------------------------------------------------------------------


def _batch(a: np.ndarray, width: int, name: str) -> np.ndarray:
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] < width:
        raise ValueError(f"{name} must have shape (n, {width}), got {np.shape(a)}")
    return arr


def state_derivative(
    state: np.ndarray,
    rotor_speed_cmd: np.ndarray,
    params: QuadrotorParams,
    drag: np.ndarray | None = None,
) -> np.ndarray:
    """Continuous-time derivative (n, 17) of eqs. 3.5-3.14 at ``state`` (n, >= 17).

    ``rotor_speed_cmd`` (n, 4) rad/s is used as given (no clipping); ``drag`` (n, 3) or (3,)
    N s/m defaults to ``params.drag``.
    """
    x = _batch(state, PHYSICS_DIM, "state")
    n = x.shape[0]
    cmd = np.ascontiguousarray(np.broadcast_to(rotor_speed_cmd, (n, 4)), dtype=np.float64)
    k = np.ascontiguousarray(
        np.broadcast_to(params.drag if drag is None else drag, (n, 3)), dtype=np.float64
    )
    out = np.empty((n, PHYSICS_DIM))
    _derivative_kernel(x, cmd, k, tuple(_physics_constants(params).tolist()), out)
    return out


def rk4_step(
    state: np.ndarray, rotor_speed_cmd: np.ndarray, dt: float, params: QuadrotorParams
) -> np.ndarray:
    """One RK4 step of size ``dt`` s of eqs. 3.5-3.14, as a new array.

    ``state`` is (n, 17) or a full (n, 23) state (the entries after 17 are copied
    unchanged); ``rotor_speed_cmd`` (n, 4) rad/s is clipped to the rotor speed range and
    held over the step; drag is ``params.drag``. The same kernel advances :meth:`Quadrotor.step`.
    """
    out = _batch(state, PHYSICS_DIM, "state").copy()
    n = out.shape[0]
    cmd = np.ascontiguousarray(np.broadcast_to(rotor_speed_cmd, (n, 4)), dtype=np.float64)
    drag = np.ascontiguousarray(params.drag, dtype=np.float64)
    _rk4_kernel(out, cmd, drag, float(dt), tuple(_physics_constants(params).tolist()))
    return out


# -- the plugin --------------------------------------------------------------------------


@DYNAMICS.register("quadrotor")
class Quadrotor(Dynamics):
    """Quadrotor of thesis section 3.3 flown by collective thrust and body-rate commands.

    Action (4,) in [-1, 1]: a[0] -> collective thrust (a[0] + 1) / 2 * 4 f_max, N;
    a[1:4] * body_rate_max -> commanded body rates, rad/s (section 4.2.2).
    State (23,): the common 13, rotor speeds (4) rad/s, PID integral (3) rad,
    body rates at the previous PID sample (3) rad/s.
    Episode parameters (3,): drag coefficients k_x, k_y, k_z, N s/m.
    """

    Params = QuadrotorParams
    state_dim = STATE_DIM
    action_dim = 4
    n_episode_params = 3

    def __init__(self, params: QuadrotorParams, *, dt: float, **context: Any) -> None:
        super().__init__(params, dt=dt, **context)
        # RK4 on the motor lag (eq. 3.9) is stable up to h / k_mot ~ 2.8; stay well inside.
        h = self.dt / params.substeps
        if h > params.motor_time_constant:
            raise ParamError(
                "substeps",
                params.substeps,
                f"dt / substeps = {h:.4f} s must not exceed motor_time_constant "
                f"= {params.motor_time_constant} s; raise substeps",
            )
        # Tuples, as the step kernel takes its constants (see the kernels' note).
        self._phys = tuple(_physics_constants(params).tolist())
        self._ctrl = tuple(_control_constants(params).tolist())
        self._rate_max = tuple(float(w) for w in params.body_rate_max)
        self._alloc_inv = allocation_inverse(params)
        self._alloc_flat = tuple(self._alloc_inv.ravel().tolist())
        self._drag = np.array(params.drag, dtype=np.float64)

    # -- episode parameters --------------------------------------------------------------
    def sample_episode_params(self, rng: np.random.Generator, n: int) -> np.ndarray:
        p = self.params
        mean = p.drag_mean_scale * self._drag
        std = p.drag_std_scale * self._drag
        return np.maximum(rng.normal(mean, std, size=(n, 3)), 0.0)

    def default_episode_params(self, n: int) -> np.ndarray:
        return np.tile(self._drag, (n, 1))

    # -- state -----------------------------------------------------------------------------
    def initial_state(self, positions: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        state = np.zeros((pos.shape[0], STATE_DIM))
        state[:, 0:3] = pos
        state[:, 6:10] = yaw_quaternion(np.broadcast_to(yaw, pos.shape[0]))
        # The same expression the PID evaluates for the hover thrust, so hover holds from
        # step 0 (the body-rate action's, whatever a subclass commands hover with).
        p = self.params
        f_coll = (Quadrotor.hover_action(self)[0] + 1.0) * 2.0 * p.f_max
        f = np.clip(self._alloc_inv[:, 0] * f_coll, p.f_min, p.f_max)
        state[:, ROTOR_SPEEDS] = np.sqrt(f / p.c_f)
        return state

    def step(self, state: np.ndarray, action: np.ndarray, episode_params: np.ndarray) -> None:
        self._check_step_arrays(state, action, episode_params)
        _step_kernel(
            state,
            action,
            episode_params,
            self.dt,
            self.params.substeps,
            self._phys,
            self._ctrl,
            self._rate_max,
            self._alloc_flat,
        )

    # -- actions ---------------------------------------------------------------------------
    def hover_action(self) -> np.ndarray:
        p = self.params
        a = np.zeros(4)
        a[0] = p.mass * p.gravity / (2.0 * p.f_max) - 1.0  # inverse of (a0 + 1) / 2 * 4 f_max = m g
        return a

    def acceleration_to_action(
        self, state: np.ndarray, acc_des: np.ndarray, yaw_des: np.ndarray
    ) -> np.ndarray:
        """Geometric layer: thrust along the body z for ``acc_des + g``, attitude error to rates.

        The thrust direction is kept within ``tilt_max`` of vertical and pointing up, since
        a quadrotor cannot push downwards; the collective thrust is the part of
        m (acc_des + g) along the current body z axis.
        """
        p = self.params
        x = np.asarray(state, dtype=np.float64).reshape(-1, self.state_dim)
        n = x.shape[0]
        acc = np.asarray(acc_des, dtype=np.float64).reshape(n, 3)
        yaw = np.broadcast_to(np.asarray(yaw_des, dtype=np.float64), (n,))
        a = acc + np.array([0.0, 0.0, p.gravity])
        # Keep some upward push so the thrust direction stays defined; 10% of g is arbitrary
        # but small enough that a commanded descent still unloads the rotors.
        a[:, 2] = np.maximum(a[:, 2], 0.1 * p.gravity)
        horizontal = np.linalg.norm(a[:, :2], axis=1)
        limit = a[:, 2] * math.tan(p.tilt_max)
        scale = np.where(horizontal > limit, limit / np.maximum(horizontal, 1e-12), 1.0)
        a[:, :2] *= scale[:, None]

        rot = rotation_matrices(x[:, 6:10])
        thrust = p.mass * np.maximum(np.einsum("ni,ni->n", a, rot[:, :, 2]), 0.0)

        z_des = a / np.linalg.norm(a, axis=1, keepdims=True)
        heading = np.stack([np.cos(yaw), np.sin(yaw), np.zeros(n)], axis=1)
        y_des = np.cross(z_des, heading)
        y_des /= np.linalg.norm(y_des, axis=1, keepdims=True)
        x_des = np.cross(y_des, z_des)
        rot_des = np.stack([x_des, y_des, z_des], axis=2)
        # e_R = vee(R_des^T R - R^T R_des) / 2, the body-frame rotation from desired to actual.
        m = np.einsum("nji,njk->nik", rot_des, rot)
        skew = m - np.transpose(m, (0, 2, 1))
        e_r = 0.5 * np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=1)
        rates = -p.attitude_gain * e_r

        out = np.empty((n, 4))
        out[:, 0] = thrust / (2.0 * p.f_max) - 1.0
        out[:, 1:4] = rates / np.asarray(self._rate_max)
        return np.clip(out, -1.0, 1.0)


# -- acceleration commands ---------------------------------------------------------------


@dataclass
class QuadrotorAccelerationParams(QuadrotorParams):
    """:class:`QuadrotorParams` and the range of the commanded acceleration."""

    acceleration_max: float = 5.0  # m/s^2, world-frame acceleration per axis at action +-1
    # -, the frame of a[0:2]: world, or heading (turned about the vertical with the
    # body's yaw: x forward, y left), the frame of a heading-frame sensor
    frame: Literal["world", "heading"] = "world"

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.frame in ("world", "heading"), "frame", self.frame, "allowed: world, heading")
        require(
            self.acceleration_max > 0.0,
            "acceleration_max",
            self.acceleration_max,
            "must be positive (m/s^2)",
        )


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _geometric_kernel(
    state, action, acc_max, gravity, mass, f_max, tilt_max, gain, rate_max, heading, out
):  # fmt: skip
    """Acceleration commands -> thrust and body-rate actions, one agent per row: what
    :meth:`Quadrotor.acceleration_to_action` gives at the current heading, the yaw rate
    passed through. With ``heading`` the command's x, y are in the heading frame and are
    turned into the world frame by the body's yaw first."""
    tan_tilt = math.tan(tilt_max)
    for i in nb.prange(state.shape[0]):
        ax = action[i, 0] * acc_max
        ay = action[i, 1] * acc_max
        if heading:
            psi = yaw_of(state[i, 6], state[i, 7], state[i, 8], state[i, 9])
            c, s = math.cos(psi), math.sin(psi)
            ax, ay = c * ax - s * ay, s * ax + c * ay
        az = max(action[i, 2] * acc_max + gravity, 0.1 * gravity)
        horizontal = math.sqrt(ax * ax + ay * ay)
        limit = az * tan_tilt
        if horizontal > limit:
            s = limit / max(horizontal, 1e-12)
            ax, ay = ax * s, ay * s
        w, x, y, z = state[i, 6], state[i, 7], state[i, 8], state[i, 9]
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(w, x, y, z)
        thrust = mass * max(ax * r02 + ay * r12 + az * r22, 0.0)
        norm = math.sqrt(ax * ax + ay * ay + az * az)
        zx, zy, zz = ax / norm, ay / norm, az / norm
        yaw = yaw_of(w, x, y, z)
        hx, hy = math.cos(yaw), math.sin(yaw)
        # y_des = z_des x heading (heading horizontal), normalized; x_des = y_des x z_des.
        yx, yy, yz = -zz * hy, zz * hx, zx * hy - zy * hx
        n_y = math.sqrt(yx * yx + yy * yy + yz * yz)
        yx, yy, yz = yx / n_y, yy / n_y, yz / n_y
        xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx
        # M = R_des^T R, M[i, k] = (column i of R_des) . (column k of R); e_R = vee(M - M^T) / 2.
        m21 = zx * r01 + zy * r11 + zz * r21
        m12 = yx * r02 + yy * r12 + yz * r22
        m02 = xx * r02 + xy * r12 + xz * r22
        m20 = zx * r00 + zy * r10 + zz * r20
        e0 = 0.5 * (m21 - m12)
        e1 = 0.5 * (m02 - m20)
        out[i, 0] = min(max(thrust / (2.0 * f_max) - 1.0, -1.0), 1.0)
        out[i, 1] = min(max(-gain * e0 / rate_max[0], -1.0), 1.0)
        out[i, 2] = min(max(-gain * e1 / rate_max[1], -1.0), 1.0)
        out[i, 3] = action[i, 3]


@DYNAMICS.register("quadrotor_acceleration")
class QuadrotorAcceleration(Quadrotor):
    """The quadrotor of :class:`Quadrotor` flown by world-frame acceleration commands.

    Action (4,) in [-1, 1]: a[0:3] * acceleration_max -> desired acceleration, world
    frame (or, with ``frame: heading``, its x and y in the heading frame: turned about
    the vertical with the body's yaw), gravity excluded, m/s^2; a[3] * body_rate_max[2]
    -> yaw rate, rad/s. Onboard,
    at each control step, the vehicle's geometric layer (the one the scripted
    controllers fly through, :meth:`Quadrotor.acceleration_to_action`: thrust along the
    body z for the acceleration plus gravity, tilt within ``tilt_max``, attitude error
    times ``attitude_gain`` as body rates) turns the command into collective thrust and
    roll and pitch rates for the same body-rate PID, motors and rigid body.
    """

    Params = QuadrotorAccelerationParams

    def __init__(self, params: QuadrotorAccelerationParams, *, dt: float, **context: Any) -> None:
        super().__init__(params, dt=dt, **context)
        self._rates = np.empty((0, 4))

    def body_rate_action(self, state: np.ndarray, action: np.ndarray) -> np.ndarray:
        """The thrust and body-rate action (n, 4) of :class:`Quadrotor` that the command
        ``action`` (n, 4) becomes in ``state`` (n, 23)."""
        p = self.params
        n = state.shape[0]
        if self._rates.shape[0] != n:
            self._rates = np.empty((n, 4))
        _geometric_kernel(
            state, np.ascontiguousarray(action, dtype=np.float64), float(p.acceleration_max),
            float(p.gravity), float(p.mass), float(p.f_max), float(p.tilt_max),
            float(p.attitude_gain), self._rate_max, p.frame == "heading", self._rates,
        )  # fmt: skip
        return self._rates

    def step(self, state: np.ndarray, action: np.ndarray, episode_params: np.ndarray) -> None:
        self._check_step_arrays(state, action, episode_params)
        super().step(state, self.body_rate_action(state, action), episode_params)

    def hover_action(self) -> np.ndarray:
        return np.zeros(4)  # no acceleration, no yaw rate

    def acceleration_to_action(
        self, state: np.ndarray, acc_des: np.ndarray, yaw_des: np.ndarray
    ) -> np.ndarray:
        """The acceleration itself over ``acceleration_max`` (in the heading frame when
        the commands are), and a yaw rate of ``attitude_gain`` per rad of heading error."""
        p = self.params
        x = np.asarray(state, dtype=np.float64).reshape(-1, self.state_dim)
        n = x.shape[0]
        acc = np.asarray(acc_des, dtype=np.float64).reshape(n, 3)
        yaw_des = np.broadcast_to(np.asarray(yaw_des, dtype=np.float64), (n,))
        yaw = yaw_of(x[:, 6], x[:, 7], x[:, 8], x[:, 9])
        error = np.angle(np.exp(1j * (yaw_des - yaw)))  # wrapped to (-pi, pi]
        out = np.empty((n, 4))
        out[:, 0:3] = acc / p.acceleration_max
        if p.frame == "heading":
            c, s = np.cos(yaw), np.sin(yaw)
            ax, ay = out[:, 0].copy(), out[:, 1].copy()
            out[:, 0], out[:, 1] = c * ax + s * ay, c * ay - s * ax
        out[:, 3] = p.attitude_gain * error / self._rate_max[2]
        return np.clip(out, -1.0, 1.0)
