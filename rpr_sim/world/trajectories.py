"""References for the controllers, with ANALYTIC derivatives (never numeric differentiation).

A :class:`Reference` maps a time ``t`` (s) to ``(position, velocity, acceleration)``, three fresh float64
arrays of shape ``(dim,)``. ``kind`` says what the numbers are:

- ``"joint"``: joint positions (rad for revolute, m for prismatic joints), dim = the robot's nq;
- ``"cartesian"``: the end-effector position in base axes (m), dim 3 (the report controls position
  only, section 4.1);
- ``"force"``: a desired force (N), dim 3, or a wrench [f; mu] (N, N m), dim 6. A force reference is
  a :class:`Setpoint` or :class:`SetpointSequence` (or any other reference) with ``kind="force"``.

``Reference.duration`` is the time (from t = 0) after which the reference no longer changes:
0 for a :class:`Setpoint`, the last switch of a :class:`SetpointSequence`, the end of a
:class:`Quintic`, ``math.inf`` for the periodic and circular ones. It is NOT the length of the run:
scenarios choose their own end time.

The shapes of the report (sections 3-5): :class:`Setpoint` (3.1, 4.1, 5.2), :class:`SetpointSequence`
(5.1: the desired frame switches at t = 5 s), :class:`SumOfSines` (3.2: one sine per joint, 3.3),
:class:`SquareWaveAcceleration` (3.3, figure 3.8), :class:`Circle` (5.4: a circle in the (y, z) plane),
:func:`section_4_2` (4.2: a circle at angular velocity omega = t), :class:`Quintic` (smooth
point-to-point moves for the controllers that feed reference accelerations forward) and
:class:`FourierSeries` (the excitation trajectory of identification, docs/identification.md).

:func:`reference_from_config` builds one from a YAML mapping; :func:`validate_reference` refuses,
before a run starts, a reference that leaves the joint limits or the workspace.

Pure numpy: this module never imports rclpy.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from rpr_sim.model.config import ConfigError, Section

KINDS = ("joint", "cartesian", "force")
TYPES = ("setpoint", "setpoint_sequence", "sum_of_sines", "square_wave_acceleration", "circle",
         "section_4_2", "quintic", "fourier_series")

_TWO_PI = 2.0 * math.pi


class _BadArgumentError(ValueError):
    """A constructor argument is wrong; ``key`` is its name, so a config loader can name the YAML key."""

    def __init__(self, key: str, message: str):
        super().__init__(f"{key}: {message}")
        self.key = key
        self.bare = message


def _vec(value: Any, key: str, dim: int | None = None) -> np.ndarray:
    """A finite 1-D float64 array (a copy), optionally of length ``dim``."""
    try:
        arr = np.array(value, dtype=np.float64).reshape(-1) if np.ndim(value) <= 1 else None
    except (TypeError, ValueError):
        arr = None
    if arr is None:
        raise _BadArgumentError(key, f"expected a list of numbers, got {value!r}")
    if dim is not None and arr.shape != (dim,):
        raise _BadArgumentError(key, f"expected {dim} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise _BadArgumentError(key, f"expected finite numbers, got {value!r}")
    return arr


def _broadcast(value: Any, key: str, dim: int) -> np.ndarray:
    """A scalar (same on every axis) or a list of ``dim`` numbers."""
    if np.ndim(value) == 0:
        return _vec([value] * dim, key, dim)
    return _vec(value, key, dim)


def _check_kind(kind: str) -> str:
    if kind not in KINDS:
        raise _BadArgumentError("kind", f"expected one of {', '.join(KINDS)}, got {kind!r}")
    return kind


class Reference:
    """A reference signal: ``sample(t) -> (position, velocity, acceleration)``, each shape (dim,).

    Subclasses precompute their arrays in ``__init__`` so that :meth:`sample` is cheap (it runs at the
    control rate). The returned arrays are fresh: the caller may keep or modify them.
    """

    dim: int
    kind: str
    duration: float

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def breakpoints(self) -> tuple[float, ...]:
        """Times where the reference switches or changes form (validation samples them too)."""
        return ()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(kind={self.kind!r}, dim={self.dim}, duration={self.duration})"


class Setpoint(Reference):
    """A constant reference: ``value`` at all times, zero velocity and acceleration."""

    def __init__(self, value: Sequence[float] | np.ndarray, kind: str = "joint"):
        self.kind = _check_kind(kind)
        self._value = _vec(value, "value")
        self.dim = self._value.size
        self._zero = np.zeros(self.dim)
        self.duration = 0.0

    @property
    def value(self) -> np.ndarray:
        return self._value.copy()

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._value.copy(), self._zero.copy(), self._zero.copy()


class SetpointSequence(Reference):
    """Piecewise-constant setpoints: ``values[i]`` from ``times[i]`` (inclusive) until ``times[i+1]``.

    Before ``times[0]`` the first value holds. The derivatives are reported as zero everywhere: a step
    has no finite derivative, so a controller that feeds the reference velocity and acceleration
    forward (inverse dynamics, sections 3.2 and 4.2) should be given a :class:`Quintic` instead.
    Section 5.1 switches the desired frame at t = 5 s: ``SetpointSequence([0, 5], [T_d1, T_d2])``.
    """

    def __init__(self, times: Sequence[float], values: Sequence[Sequence[float]] | np.ndarray,
                 kind: str = "joint"):
        self.kind = _check_kind(kind)
        t = _vec(times, "times")
        if t.size == 0:
            raise _BadArgumentError("times", "expected at least one switch time")
        if t[0] < 0.0:
            raise _BadArgumentError("times", f"expected times >= 0, got {t[0]:g}")
        if np.any(np.diff(t) <= 0.0):
            raise _BadArgumentError("times", f"expected strictly increasing times, got {t.tolist()}")
        if isinstance(values, np.ndarray) and values.ndim != 2:
            raise _BadArgumentError("values", "expected a list of vectors")
        if len(values) != t.size:
            raise _BadArgumentError("values", f"expected {t.size} vectors (one per time), got {len(values)}")
        rows = [_vec(v, f"values[{i}]") for i, v in enumerate(values)]
        dim = rows[0].size
        for i, r in enumerate(rows):
            if r.size != dim:
                raise _BadArgumentError(f"values[{i}]", f"expected {dim} numbers, got {r.size}")
        self.dim = dim
        self._times = [float(x) for x in t]
        self._values = np.array(rows)
        self._zero = np.zeros(dim)
        self.duration = self._times[-1]

    @property
    def times(self) -> list[float]:
        return list(self._times)

    def breakpoints(self) -> tuple[float, ...]:
        return tuple(self._times)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        i = bisect.bisect_right(self._times, t) - 1
        return self._values[max(i, 0)].copy(), self._zero.copy(), self._zero.copy()


def _ragged(value: Any, key: str, dim: int) -> list[list[float]]:
    """Per-joint components: a scalar (every joint, one component), or ``dim`` entries that are each a
    number (one component) or a list of numbers (several components)."""
    if not isinstance(value, list | tuple | np.ndarray):
        value = [value] * dim
    if not isinstance(value, list | tuple | np.ndarray) or len(value) != dim:
        n = len(value) if isinstance(value, list | tuple | np.ndarray) else "not a list"
        raise _BadArgumentError(key, f"expected a number or {dim} entries (one per axis), got {n}")
    out: list[list[float]] = []
    for j, entry in enumerate(value):
        items = list(entry) if isinstance(entry, list | tuple | np.ndarray) else [entry]
        row = []
        for x in items:
            if isinstance(x, bool) or not isinstance(x, int | float | np.floating | np.integer) \
                    or not math.isfinite(float(x)):
                raise _BadArgumentError(f"{key}[{j}]", f"expected finite numbers, got {entry!r}")
            row.append(float(x))
        out.append(row)
    return out


class SumOfSines(Reference):
    """Per axis j: ``q_j(t) = offset_j + sum_k A_jk sin(2 pi f_jk t + phi_jk)``, derivatives analytic.

    ``amplitude``, ``frequency_hz`` and ``phase`` (rad) are each a scalar (every axis), or one entry per
    axis that is a number or a list of components. Axis j has as many components as its longest entry;
    a number is repeated over them, lists must have exactly that length. Section 3.2 uses three sines,
    one per joint: ``SumOfSines(q0, [A1, A2, A3], [f1, f2, f3])``.
    """

    def __init__(self, offset: Sequence[float] | np.ndarray, amplitude: Any, frequency_hz: Any,
                 phase: Any = 0.0, kind: str = "joint"):
        self.kind = _check_kind(kind)
        self._offset = _vec(offset, "offset")
        dim = self.dim = self._offset.size
        amp = _ragged(amplitude, "amplitude", dim)
        freq = _ragged(frequency_hz, "frequency_hz", dim)
        ph = _ragged(phase, "phase", dim)
        k_max = max(max(len(a), len(f), len(p)) for a, f, p in zip(amp, freq, ph, strict=True))
        A = np.zeros((dim, k_max))
        W = np.zeros((dim, k_max))
        P = np.zeros((dim, k_max))
        for j in range(dim):
            n = max(len(amp[j]), len(freq[j]), len(ph[j]))
            for name, rows, M, scale in (("amplitude", amp, A, 1.0), ("frequency_hz", freq, W, _TWO_PI),
                                         ("phase", ph, P, 1.0)):
                row = rows[j]
                if len(row) == 1:
                    row = row * n
                elif len(row) != n:
                    raise _BadArgumentError(f"{name}[{j}]", f"expected 1 or {n} components (as many as the "
                                                       f"other entries for this axis), got {len(row)}")
                M[j, :n] = np.array(row) * scale
        self._A, self._W, self._P = A, W, P
        self._AW = A * W
        self._AW2 = A * W * W
        self.duration = math.inf
        self._single = k_max == 1  # one sine per axis: no sums over components (3x faster)
        if self._single:
            self._w1, self._p1, self._a1 = W[:, 0].copy(), P[:, 0].copy(), A[:, 0].copy()
            self._aw1, self._maw2 = self._AW[:, 0].copy(), -self._AW2[:, 0]

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self._single:
            arg = self._w1 * t + self._p1
            s = np.sin(arg)
            return self._offset + self._a1 * s, self._aw1 * np.cos(arg), self._maw2 * s
        arg = self._W * t + self._P
        s = np.sin(arg)
        c = np.cos(arg)
        return (self._offset + (self._A * s).sum(axis=1), (self._AW * c).sum(axis=1),
                -(self._AW2 * s).sum(axis=1))


class SquareWaveAcceleration(Reference):
    """A periodic square wave in acceleration, with velocity and position integrated in closed form.

    Per axis: acceleration ``+a`` on the first half of each period ``T`` and ``-a`` on the second, starting
    from ``q(0) = q0``, ``q'(0) = qd0`` (section 3.3, figure 3.8). The velocity is a triangle wave with
    period T; the position is piecewise quadratic and advances by ``(qd0 + a T / 4) T`` per period, so
    ``qd0 = -a T / 4`` gives a periodic position (mean velocity zero). :meth:`sample` evaluates the closed
    form from the period index ``n`` and the exact remainder ``fmod(t, T)``: no state, no accumulated
    error, exact at any t (t < 0 continues the same periodic law backwards). At a switch the
    acceleration takes the value of the half period that starts there.
    """

    def __init__(self, q0: Sequence[float] | np.ndarray, qd0: Any, amplitude: Any, period: Any,
                 kind: str = "joint"):
        self.kind = _check_kind(kind)
        self._q0 = _vec(q0, "q0")
        dim = self.dim = self._q0.size
        self._v0 = _broadcast(qd0, "qd0", dim)
        self._a = _broadcast(amplitude, "amplitude", dim)
        T = self._T = _broadcast(period, "period", dim)
        if np.any(T <= 0.0):
            raise _BadArgumentError("period", f"expected periods > 0, got {T.tolist()}")
        a, v0 = self._a, self._v0
        self._half = T / 2.0
        self._drift = v0 * T + a * T * T / 4.0          # position gain over one full period
        self._q_half = v0 * self._half + a * self._half**2 / 2.0   # gain over the first half
        self._v_half = v0 + a * self._half
        self.duration = math.inf

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        T = self._T
        tau = np.fmod(t, T)                       # exact: t - n T with the integer n = trunc(t / T)
        tau = np.where(tau < 0.0, tau + T, tau)
        n = np.rint((t - tau) / T)
        first = tau < self._half
        s = np.where(first, tau, tau - self._half)
        a, v0 = self._a, self._v0
        acc = np.where(first, a, -a)
        v_start = np.where(first, v0, self._v_half)
        q_start = self._q0 + n * self._drift + np.where(first, 0.0, self._q_half)
        return q_start + v_start * s + 0.5 * acc * s * s, v_start + acc * s, acc


def _orthonormal_axes(normal: Any, u: Any, v: Any) -> tuple[np.ndarray, np.ndarray]:
    """The in-plane axes (u, v) of a circle, from its normal or given explicitly (orthonormal)."""
    if normal is not None:
        if u is not None or v is not None:
            raise _BadArgumentError("normal", "give either normal or both u and v, not both")
        n = _vec(normal, "normal", 3)
        norm = float(np.linalg.norm(n))
        if norm < 1e-12:
            raise _BadArgumentError("normal", "the normal must not be the zero vector")
        n /= norm
        e = np.zeros(3)
        e[int(np.argmin(np.abs(n)))] = 1.0       # the base axis least aligned with n (first on ties)
        uu = e - (e @ n) * n
        uu /= np.linalg.norm(uu)
        return uu, np.cross(n, uu)
    if u is None or v is None:
        raise _BadArgumentError("normal" if u is None and v is None else ("u" if u is None else "v"),
                           "give the plane of the circle: normal, or both u and v")
    uu, vv = _vec(u, "u", 3), _vec(v, "v", 3)
    for name, x in (("u", uu), ("v", vv)):
        if np.linalg.norm(x) < 1e-12:
            raise _BadArgumentError(name, "must not be the zero vector")
    uu = uu / np.linalg.norm(uu)
    vv = vv / np.linalg.norm(vv)
    if abs(float(uu @ vv)) > 1e-6:
        raise _BadArgumentError("v", f"u and v must be orthogonal (u.v = {float(uu @ vv):.3g})")
    return uu, vv


class FourierSeries(Reference):
    """A finite Fourier series per axis (Swevers' excitation trajectory), derivatives analytic:

        q_j(t)  = q0_j + sum_l [a_jl / (w_f l) sin(w_f l t) - b_jl / (w_f l) cos(w_f l t)]
        q̇_j(t)  = sum_l [a_jl cos(w_f l t) + b_jl sin(w_f l t)]
        q̈_j(t)  = sum_l w_f l [-a_jl sin(w_f l t) + b_jl cos(w_f l t)]

    with w_f = 2 pi ``base_frequency_hz`` and l = 1 .. L harmonics. ``a`` and ``b`` are one list of L
    numbers per axis (the velocity amplitudes, in rad/s or m/s); the series is periodic with period
    1 / base_frequency_hz, so an excitation repeated over whole periods averages the noise. Swevers,
    Ganseman, Tükel, De Schutter, Van Brussel, IEEE Trans. Robotics and Automation 13(5), 1997.
    """

    def __init__(self, offset: Sequence[float] | np.ndarray, base_frequency_hz: float, a: Any, b: Any,
                 kind: str = "joint"):
        self.kind = _check_kind(kind)
        self._offset = _vec(offset, "offset")
        dim = self.dim = self._offset.size
        if isinstance(base_frequency_hz, bool) or not isinstance(base_frequency_hz, int | float | np.floating) \
                or not math.isfinite(float(base_frequency_hz)) or base_frequency_hz <= 0.0:
            raise _BadArgumentError("base_frequency_hz", f"expected a frequency > 0, got {base_frequency_hz!r}")
        rows = {}
        for key, value in (("a", a), ("b", b)):
            r = _ragged(value, key, dim)
            if len({len(x) for x in r}) != 1:
                raise _BadArgumentError(key, "expected the same number of harmonics on every axis, got "
                                             f"{[len(x) for x in r]}")
            rows[key] = np.array(r)
        if rows["a"].shape != rows["b"].shape:
            raise _BadArgumentError("b", f"expected {rows['a'].shape[1]} harmonics per axis (as a), "
                                         f"got {rows['b'].shape[1]}")
        self._A, self._B = rows["a"], rows["b"]
        self.harmonics = self._A.shape[1]
        self.base_frequency_hz = float(base_frequency_hz)
        self._w = _TWO_PI * self.base_frequency_hz * np.arange(1, self.harmonics + 1)  # w_f l
        self.duration = math.inf

    @property
    def offset(self) -> np.ndarray:
        return self._offset.copy()

    @property
    def a(self) -> np.ndarray:
        return self._A.copy()

    @property
    def b(self) -> np.ndarray:
        return self._B.copy()

    @property
    def period(self) -> float:
        return 1.0 / self.base_frequency_hz

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        arg = self._w * t
        s, c = np.sin(arg), np.cos(arg)
        A, B, w = self._A, self._B, self._w
        return (self._offset + ((A * s - B * c) / w).sum(axis=1), (A * c + B * s).sum(axis=1),
                ((B * c - A * s) * w).sum(axis=1))


class Circle(Reference):
    """A Cartesian circle in any plane: ``p = c + r (cos(theta) u + sin(theta) v)``.

    The plane is given by ``normal`` (then u is the base axis least aligned with the normal, projected
    onto the plane, and ``v = normal x u``, so theta turns counter-clockwise about the normal; for
    normal = z: u = x, v = y; for normal = x: u = y, v = z) or by two orthogonal axes ``u``, ``v``
    (normalised). The phase is

        theta(t) = phase + omega * R(t) + alpha t^2 / 2,

    with ``omega = angular_velocity`` (rad/s), ``alpha = angular_acceleration`` (rad/s^2) and
    ``R(t) = t`` without a ramp. With ``ramp_time = T_r > 0`` the angular velocity from ``omega`` rises
    smoothly from 0 (smoothstep 3x^2 - 2x^3, x = t / T_r) so that velocity and acceleration start at
    zero and stay continuous: ``R(t) = T_r (x^3 - x^4 / 2)`` for t <= T_r and ``t - T_r / 2`` after;
    for t < 0 the ramped term is held at 0. The alpha term is not ramped. Section 5.4 draws a circle in
    the (y, z) plane: ``normal = [1, 0, 0]``.
    """

    def __init__(self, center: Sequence[float] | np.ndarray, radius: float, *, normal: Any = None,
                 u: Any = None, v: Any = None, angular_velocity: float = 0.0, phase: float = 0.0,
                 angular_acceleration: float = 0.0, ramp_time: float = 0.0):
        self.kind = "cartesian"
        self.dim = 3
        self._c = _vec(center, "center", 3)
        for key, x in (("radius", radius), ("angular_velocity", angular_velocity), ("phase", phase),
                       ("angular_acceleration", angular_acceleration), ("ramp_time", ramp_time)):
            if isinstance(x, bool) or not isinstance(x, int | float | np.floating | np.integer) \
                    or not math.isfinite(float(x)):
                raise _BadArgumentError(key, f"expected a finite number, got {x!r}")
        if radius <= 0.0:
            raise _BadArgumentError("radius", f"expected a radius > 0, got {radius:g}")
        if ramp_time < 0.0:
            raise _BadArgumentError("ramp_time", f"expected ramp_time >= 0, got {ramp_time:g}")
        self._u, self._v = _orthonormal_axes(normal, u, v)
        self.normal = np.cross(self._u, self._v)
        self.center = self._c.copy()
        self.radius = float(radius)
        self._omega = float(angular_velocity)
        self._phase = float(phase)
        self._alpha = float(angular_acceleration)
        self._ramp = float(ramp_time)
        self._ru = self.radius * self._u
        self._rv = self.radius * self._v
        self.duration = math.inf

    @property
    def u(self) -> np.ndarray:
        return self._u.copy()

    @property
    def v(self) -> np.ndarray:
        return self._v.copy()

    def breakpoints(self) -> tuple[float, ...]:
        return (self._ramp,) if self._ramp > 0.0 else ()

    def phase_at(self, t: float) -> tuple[float, float, float]:
        """theta, theta', theta'' at time t."""
        w, Tr = self._omega, self._ramp
        if Tr > 0.0 and t < Tr:
            if t <= 0.0:
                r, rd, rdd = 0.0, 0.0, 0.0
            else:
                x = t / Tr
                r, rd, rdd = Tr * (x**3 - 0.5 * x**4), 3.0 * x * x - 2.0 * x**3, (6.0 * x - 6.0 * x * x) / Tr
        elif Tr > 0.0:
            r, rd, rdd = t - 0.5 * Tr, 1.0, 0.0
        else:
            r, rd, rdd = t, 1.0, 0.0
        th = self._phase + w * r + 0.5 * self._alpha * t * t
        return th, w * rd + self._alpha * t, w * rdd + self._alpha

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        th, thd, thdd = self.phase_at(t)
        c, s = math.cos(th), math.sin(th)
        radial = c * self._ru + s * self._rv          # p - center
        tangent = c * self._rv - s * self._ru         # d(radial)/d(theta)
        return self._c + radial, thd * tangent, thdd * tangent - (thd * thd) * radial


def section_4_2(center: Sequence[float] | np.ndarray, radius: float, *, normal: Any = None, u: Any = None,
                v: Any = None, phase: float = 0.0, angular_acceleration: float = 1.0) -> Circle:
    """The operational-space trajectory of section 4.2 (figure 4.4): a circle "with a velocity of omega = t".

    Interpretation: the angular velocity grows linearly with time, theta'(t) = alpha t with alpha = 1 rad/s^2
    by default, so ``theta(t) = phase + alpha t^2 / 2`` (a :class:`Circle` with ``angular_velocity = 0``).
    Reading "omega = t" as theta = omega t = t^2 would make the velocity 2t, not t, so it is rejected.
    The report gives neither centre, radius nor plane: they come from the scenario. The angular velocity
    is unbounded, so the scenario's end time must keep the arm within its velocity limits.
    """
    return Circle(center, radius, normal=normal, u=u, v=v, angular_velocity=0.0, phase=phase,
                  angular_acceleration=angular_acceleration)


class Quintic(Reference):
    """Point-to-point move from ``start`` to ``goal`` over ``[t0, t0 + duration]``, along a straight line.

    ``p = start + (goal - start) s(x)``, ``s = 10 x^3 - 15 x^4 + 6 x^5``, ``x = (t - t0) / duration``:
    zero velocity and acceleration at both ends. Holds ``start`` before t0 and ``goal`` afterwards.
    Works for joint and Cartesian (or force) references alike.
    """

    def __init__(self, start: Sequence[float] | np.ndarray, goal: Sequence[float] | np.ndarray,
                 t0: float = 0.0, duration: float = 1.0, kind: str = "joint"):
        self.kind = _check_kind(kind)
        self._start = _vec(start, "start")
        self.dim = self._start.size
        self._goal = _vec(goal, "goal", self.dim)
        for key, x in (("t0", t0), ("duration", duration)):
            if isinstance(x, bool) or not isinstance(x, int | float | np.floating | np.integer) \
                    or not math.isfinite(float(x)):
                raise _BadArgumentError(key, f"expected a finite number, got {x!r}")
        if duration <= 0.0:
            raise _BadArgumentError("duration", f"expected a duration > 0, got {duration:g}")
        self._t0 = float(t0)
        self._T = float(duration)
        self._delta = self._goal - self._start
        self._zero = np.zeros(self.dim)
        self.duration = max(self._t0 + self._T, 0.0)

    def breakpoints(self) -> tuple[float, ...]:
        return (self._t0, self._t0 + self._T)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = (t - self._t0) / self._T
        if x <= 0.0:
            return self._start.copy(), self._zero.copy(), self._zero.copy()
        if x >= 1.0:
            return self._goal.copy(), self._zero.copy(), self._zero.copy()
        x2 = x * x
        x3 = x2 * x
        s = x3 * (10.0 - 15.0 * x + 6.0 * x2)
        sd = 30.0 * x2 * (1.0 - 2.0 * x + x2) / self._T
        sdd = 60.0 * x * (1.0 - 3.0 * x + 2.0 * x2) / (self._T * self._T)
        d = self._delta
        return self._start + s * d, sd * d, sdd * d


# ----------------------------------------------------------------------------------------------- config

def _view(section: Section, key: str, value: Any) -> Section:
    """A one-key Section over ``value`` that reports errors as ``<section path>.<key>`` and evaluates
    number expressions with the section's symbols, for values nested inside lists."""
    return Section({key: value}, file=section.file, path=section.path,
                   symbols=getattr(section, "symbols", None))


def _vector_list(section: Section, key: str, dim: int) -> list[list[float]]:
    """A non-empty list of vectors of ``dim`` numbers; a bad row is named ``key[i]``."""
    value = section.raw(key)
    if not isinstance(value, list) or not value:
        raise section.error(key, f"expected a non-empty list of vectors of {dim} numbers, got {value!r}")
    out = []
    for i, row in enumerate(value):
        name = f"{key}[{i}]"
        if not isinstance(row, list):
            raise section.error(name, f"expected a list of {dim} numbers, got {row!r}")
        out.append(_view(section, name, row).vector(name, length=dim))
    return out


def _per_axis(section: Section, key: str, default: Any = ...) -> Any:
    """A number, or a list whose entries are numbers or lists of numbers (see SumOfSines); expressions
    such as ``pi/2`` are evaluated. The shape is checked by the constructor."""
    value = section.raw(key, default)
    if not isinstance(value, list):
        return section.number(key, default)
    out: list[Any] = []
    for j, entry in enumerate(value):
        name = f"{key}[{j}]"
        view = _view(section, name, entry)
        out.append(view.vector(name) if isinstance(entry, list) else view.number(name))
    return out


def _plane_keys(section: Section) -> dict[str, Any]:
    """``normal: [3]`` or ``u: [3]`` and ``v: [3]`` (exactly one form)."""
    if section.has("normal"):
        if section.has("u") or section.has("v"):
            raise section.error("u" if section.has("u") else "v",
                                "give either normal or both u and v, not both")
        return {"normal": section.vector("normal", length=3)}
    if section.has("u") or section.has("v"):
        return {"u": section.vector("u", length=3), "v": section.vector("v", length=3)}
    raise section.error("normal", "missing: give the circle's plane as normal, or as both u and v")


def reference_from_config(section: Section, kind: str, dim: int) -> Reference:
    """Build a reference from a YAML mapping ``{type: <type>, <the type's keys>}``.

    ``kind`` (joint, cartesian or force) and ``dim`` come from the scenario (the controller and robot);
    every vector key must have ``dim`` numbers (a scalar is repeated on every axis). Keys per type::

        setpoint:                 value
        setpoint_sequence:        times (strictly increasing, >= 0), values (one dim-vector per time)
        sum_of_sines:             offset, amplitude, frequency_hz, phase (default 0) - see SumOfSines
        square_wave_acceleration: q0, qd0 (default 0), amplitude, period (> 0; scalar or per axis)
        circle:                   center, radius, normal | (u, v), angular_velocity, phase (0),
                                  angular_acceleration (0), ramp_time (0)          [cartesian, dim 3]
        section_4_2:              center, radius, normal | (u, v), phase (0),
                                  angular_acceleration (1)                          [cartesian, dim 3]
        quintic:                  start, goal, t0 (default 0), duration (> 0)
        fourier_series:           offset, base_frequency_hz (> 0), a, b (one list of L harmonics per
                                  axis each) - see FourierSeries (Swevers' excitation)

    Raises :class:`ConfigError` naming the bad key; unknown keys are errors.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    if not isinstance(dim, int) or dim < 1:
        raise ValueError(f"dim must be a positive integer, got {dim!r}")
    typ = section.string("type", choices=TYPES)
    args: dict[str, Any]
    try:
        if typ == "setpoint":
            ref: Reference = Setpoint(section.vector("value", length=dim), kind=kind)
        elif typ == "setpoint_sequence":
            times = section.vector("times")
            values = _vector_list(section, "values", dim)
            ref = SetpointSequence(times, values, kind=kind)
        elif typ == "sum_of_sines":
            ref = SumOfSines(section.vector("offset", length=dim), _per_axis(section, "amplitude"),
                             _per_axis(section, "frequency_hz"), _per_axis(section, "phase", 0.0), kind=kind)
        elif typ == "square_wave_acceleration":
            ref = SquareWaveAcceleration(
                section.vector("q0", length=dim), section.vector("qd0", 0.0, length=dim),
                section.vector("amplitude", length=dim), section.vector("period", length=dim, min=0.0),
                kind=kind)
        elif typ in ("circle", "section_4_2"):
            if kind != "cartesian" or dim != 3:
                raise section.error("type", f"a {typ} is a Cartesian position reference (dim 3); this "
                                            f"scenario needs a {kind} reference of dim {dim}")
            args = {"center": section.vector("center", length=3),
                    "radius": section.number("radius", min=0.0, exclusive_min=True),
                    "phase": section.number("phase", 0.0), **_plane_keys(section)}
            if typ == "circle":
                ref = Circle(**args, angular_velocity=section.number("angular_velocity"),
                             angular_acceleration=section.number("angular_acceleration", 0.0),
                             ramp_time=section.number("ramp_time", 0.0, min=0.0))
            else:
                ref = section_4_2(**args, angular_acceleration=section.number("angular_acceleration", 1.0))
        elif typ == "fourier_series":
            ref = FourierSeries(section.vector("offset", length=dim), section.number("base_frequency_hz"),
                                _per_axis(section, "a"), _per_axis(section, "b"), kind=kind)
        else:  # quintic
            ref = Quintic(section.vector("start", length=dim), section.vector("goal", length=dim),
                          section.number("t0", 0.0), section.number("duration", min=0.0, exclusive_min=True),
                          kind=kind)
    except _BadArgumentError as exc:
        raise section.error(exc.key, exc.bare) from None
    if ref.dim != dim:  # e.g. a sum_of_sines whose offset had the right length cannot differ; belt and braces
        raise section.error("type", f"built a reference of dim {ref.dim}, expected {dim}")
    section.done()
    return ref


# ------------------------------------------------------------------------------------------- validation

class UnreachableReferenceError(ValueError):
    """A reference leaves the robot's joint limits or workspace. ``time`` (s) is the first failing sample
    time and ``reason`` says what failed."""

    def __init__(self, time: float, reason: str):
        self.time = float(time)
        self.reason = reason
        super().__init__(f"reference unreachable at t = {time:.6g} s: {reason}")


def _is_unreachable_error(exc: BaseException) -> bool:
    return any(c.__name__ == "UnreachableError" for c in type(exc).__mro__)


def sample_times(ref: Reference, t_end: float, dt: float = 0.01) -> np.ndarray:
    """The times :func:`validate_reference` checks: 0, dt, 2 dt, ..., t_end, and the breakpoints between."""
    if not (math.isfinite(t_end) and t_end >= 0.0):
        raise ValueError(f"t_end must be a finite time >= 0, got {t_end!r}")
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be > 0, got {dt!r}")
    n = math.floor(t_end / dt + 1e-9)
    grid = np.arange(n + 1) * dt
    extra = [b for b in ref.breakpoints() if 0.0 <= b <= t_end]
    return np.unique(np.concatenate([grid[grid <= t_end], [t_end], extra]))


def validate_reference(ref: Reference, model: Any, t_end: float, dt: float = 0.01) -> None:
    """Refuse, before the run, a reference the robot cannot follow on ``[0, t_end]``, sampled every ``dt``.

    - joint: position within ``model.lower``/``model.upper`` and |velocity| within ``model.velocity_limit``;
    - cartesian: every position reachable, ``model.ik(p, q_hint=previous q)`` must not raise
      ``UnreachableError`` (the solution of the previous sample is the hint, so a branch is followed);
    - force: only finiteness is checked.

    Raises :class:`UnreachableReferenceError` with the first failing time and the reason.
    """
    tol = 1e-9
    times = sample_times(ref, t_end, dt)
    if ref.kind == "joint":
        lower = np.asarray(model.lower, dtype=float)
        upper = np.asarray(model.upper, dtype=float)
        vmax = np.asarray(model.velocity_limit, dtype=float)
        if ref.dim != int(model.nq):
            raise ValueError(f"a joint reference of dim {ref.dim} for a robot with {model.nq} joints")
    elif ref.kind == "cartesian" and ref.dim != 3:
        raise ValueError(f"a Cartesian reference must be a position (dim 3), got dim {ref.dim}")
    q_hint = None
    for t in times:
        t = float(t)
        p, v, a = ref.sample(t)
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v)) and np.all(np.isfinite(a))):
            raise UnreachableReferenceError(t, "the reference is not finite")
        if ref.kind == "joint":
            for j in range(ref.dim):
                if p[j] < lower[j] - tol:
                    raise UnreachableReferenceError(
                        t, f"joint {j + 1} position {p[j]:.6g} below its lower limit {lower[j]:.6g}")
                if p[j] > upper[j] + tol:
                    raise UnreachableReferenceError(
                        t, f"joint {j + 1} position {p[j]:.6g} above its upper limit {upper[j]:.6g}")
                if abs(v[j]) > vmax[j] + tol:
                    raise UnreachableReferenceError(
                        t, f"joint {j + 1} velocity {v[j]:.6g} exceeds its limit {vmax[j]:.6g}")
        elif ref.kind == "cartesian":
            try:
                q_hint = model.ik(p, q_hint=q_hint)
            except Exception as exc:
                if not _is_unreachable_error(exc):
                    raise
                where = np.array2string(p, precision=4)
                raise UnreachableReferenceError(
                    t, f"position {where} is outside the workspace ({exc})") from None


__all__ = [
    "KINDS",
    "TYPES",
    "Circle",
    "ConfigError",
    "FourierSeries",
    "Quintic",
    "Reference",
    "Setpoint",
    "SetpointSequence",
    "SquareWaveAcceleration",
    "SumOfSines",
    "UnreachableReferenceError",
    "reference_from_config",
    "sample_times",
    "section_4_2",
    "validate_reference",
]
