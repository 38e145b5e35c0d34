"""The plant: the robot integrated under a held torque and contact wrench (pure, no rclpy).

Both the plant node and ``core_loop`` drive this object, so the node graph and the in-process run
compute the same trajectory bit for bit. Time is an integer step count k; t_k = k · period_ns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rpr_sim.model import RobotModel, within_limits
from rpr_sim.model.rotations import quaternion_floats, quaternion_from_matrix
from rpr_sim.world.integrate import DivergenceError, Integrator
from rpr_sim.world.sensors import Sensors, SensorSpec


@dataclass
class PlantCounters:
    """What the plant refused, clamped or substituted, for the diagnostics topic and the summary."""

    steps: int = 0
    rejected_commands: dict[str, int] = field(default_factory=dict)
    rejected_wrenches: dict[str, int] = field(default_factory=dict)
    clamped_wrenches: int = 0
    saturation_events: list[int] = field(default_factory=list)
    safe_hold_steps: int = 0
    watchdog_trips: int = 0

    def reject_command(self, reason: str) -> None:
        self.rejected_commands[reason] = self.rejected_commands.get(reason, 0) + 1

    def reject_wrench(self, reason: str) -> None:
        self.rejected_wrenches[reason] = self.rejected_wrenches.get(reason, 0) + 1

    def values(self) -> dict[str, int]:
        """The counters as flat key/value pairs (the /plant/diagnostics KeyValues, in this order)."""
        return {
            "step": self.steps,
            "rejected_commands": sum(self.rejected_commands.values()),
            **{f"rejected_commands.{k}": v for k, v in sorted(self.rejected_commands.items())},
            "rejected_wrenches": sum(self.rejected_wrenches.values()),
            **{f"rejected_wrenches.{k}": v for k, v in sorted(self.rejected_wrenches.items())},
            "clamped_wrenches": self.clamped_wrenches,
            "saturation_events": sum(self.saturation_events),
            "safe_hold_steps": self.safe_hold_steps,
            "watchdog_trips": self.watchdog_trips,
        }


class CommandError(ValueError):
    """An effort command the plant refuses; ``reason`` is a short key for the counters."""

    def __init__(self, reason: str, message: str):
        self.reason = reason
        super().__init__(message)


class PlantOutputs:
    """Everything the plant publishes at step k. The end-effector pose and twist are computed when first
    read (a loop that records nothing and has no contact never needs them)."""

    __slots__ = ("_model", "_pose", "_twist", "ee_wrench", "effort", "k", "q", "qd", "t_ns", "true_q", "true_qd")

    def __init__(self, model: RobotModel, k: int, t_ns: int, q: np.ndarray, qd: np.ndarray, effort: np.ndarray,
                 ee_wrench: np.ndarray, true_q: np.ndarray | None = None, true_qd: np.ndarray | None = None):
        self._model = model
        # q, qd, effort, ee_wrench: what /joint_states and /ee_wrench say (with sensors: the readings,
        # rpr_sim.world.sensors); true_q, true_qd: the state, from which /ee_pose and /ee_twist come
        self.k, self.t_ns, self.q, self.qd = k, t_ns, q, qd
        self.true_q = q if true_q is None else true_q
        self.true_qd = qd if true_qd is None else true_qd
        self.effort = effort  # the torque applied over the last step (zero at k = 0)
        self.ee_wrench = ee_wrench  # h_e applied over the last step (the sensor; see rpr_interfaces.topics)
        self._pose: np.ndarray | None = None
        self._twist: np.ndarray | None = None

    def _fk(self) -> np.ndarray:
        if self._pose is None:
            self._pose = self._model.fk(self.true_q)
        return self._pose

    @property
    def ee_transform(self) -> np.ndarray:
        """The end effector's 4x4 pose in the base frame (do not modify: it is cached)."""
        return self._fk()

    @property
    def ee_position(self) -> np.ndarray:
        return self._fk()[:3, 3].copy()

    @property
    def ee_quaternion(self) -> np.ndarray:
        """x, y, z, w."""
        return quaternion_from_matrix(self._fk()[:3, :3])

    @property
    def ee_twist(self) -> np.ndarray:
        """[v; ω], base axes."""
        if self._twist is None:
            self._twist = self._model.ee_velocity(self.true_q, self.true_qd)
        return self._twist

    def ee_floats(self) -> tuple[list[float], tuple[float, float, float, float], list[float]]:
        """(ee_position, ee_quaternion, ee_twist) as Python floats, from one kinematics pass (the same
        bits as the three properties): what the plant node publishes every step."""
        H, twist = self._model.ee_transform_and_twist(self.true_q, self.true_qd)
        rows = H.tolist()
        return [rows[0][3], rows[1][3], rows[2][3]], quaternion_floats(rows), twist.tolist()


class Plant:
    """The simulated arm. ``apply(tau, contact_wrench)`` advances one control period.

    With ``sensors`` (a SensorSpec that is enabled) ``outputs()`` holds each step's readings
    (rpr_sim.world.sensors), measured once when the plant reaches the step; the state stays exact."""

    def __init__(self, model: RobotModel, q0: np.ndarray, qd0: np.ndarray, *, dt: float, substeps: int = 1,
                 method: str = "rk4", effort_limit: np.ndarray | None = None,
                 max_contact_force: float = 1e4, safe_damping: np.ndarray | None = None,
                 sensors: SensorSpec | None = None):
        self.model = model
        n = model.nq
        self.q = np.array(q0, dtype=float).reshape(-1)
        self.qd = np.array(qd0, dtype=float).reshape(-1)
        if self.q.shape != (n,) or self.qd.shape != (n,):
            raise ValueError(f"initial state: expected {n} positions and {n} velocities, "
                             f"got {self.q.size} and {self.qd.size}")
        if not (np.all(np.isfinite(self.q)) and np.all(np.isfinite(self.qd))):
            raise ValueError("initial state: non-finite values")
        dt_ns = round(dt * 1e9)
        if dt_ns <= 0 or abs(dt_ns - dt * 1e9) > 1e-3:
            raise ValueError(f"dt must be a positive whole number of nanoseconds, got {dt!r} s")
        self.integrator = Integrator(model, dt_ns / 1e9, method=method, substeps=substeps)
        self.period_ns = dt_ns * int(substeps)
        self.effort_limit = model.effort_limit.copy() if effort_limit is None else np.asarray(effort_limit, float)
        self.max_contact_force = float(max_contact_force)
        self.safe_damping = (np.full(n, 5.0) if safe_damping is None else np.asarray(safe_damping, float))
        # The safe hold's damping is held over a whole control period T: in discrete time it is stable only
        # for D T / B_ii < 2. Clamp it to B_ii / T (half that bound) and say so (joint 3: B33 = 5.2e-3).
        self.notes: list[str] = []
        limit = np.diag(model.mass_matrix(self.q)) / (dt_ns * int(substeps) / 1e9)
        over = self.safe_damping > limit
        if over.any():
            for i in np.nonzero(over)[0]:
                self.notes.append(f"safe_damping on {model.joint_names[i]} lowered from {self.safe_damping[i]:g} to "
                                  f"{limit[i]:.3g} (B_ii / T) so that the safe hold is stable at this control period")
            self.safe_damping = np.minimum(self.safe_damping, limit)
        self.k = 0
        self.effort = np.zeros(n)
        self.h_e = np.zeros(6)
        self.counters = PlantCounters(saturation_events=[0] * n)
        self._limits = self.effort_limit.tolist()
        self._no_wrench = np.zeros(6)
        self._no_wrench.flags.writeable = False  # shared by every step without contact
        if sensors is not None and sensors.n != n:
            raise ValueError(f"sensors: expected {n} joints' values, got {sensors.n}")
        self.sensors = Sensors(sensors) if sensors is not None and sensors.enabled else None
        self._readings = self._measure()

    @property
    def t_ns(self) -> int:
        return self.k * self.period_ns

    def _measure(self) -> tuple[np.ndarray, ...] | None:
        """The sensors' readings of the current step (None without sensors)."""
        if self.sensors is None:
            return None
        return self.sensors.measure(self.q, self.qd, self.effort, self.h_e)

    def outputs(self) -> PlantOutputs:
        if self._readings is None:
            return PlantOutputs(self.model, self.k, self.t_ns, self.q, self.qd, self.effort, self.h_e)
        q, qd, effort, wrench = self._readings
        return PlantOutputs(self.model, self.k, self.t_ns, q, qd, effort, wrench, true_q=self.q, true_qd=self.qd)

    def check_command(self, tau: np.ndarray, names: list[str] | None = None) -> np.ndarray:
        """A valid torque vector, or CommandError (wrong size, wrong joint names, non-finite)."""
        n = self.model.nq
        if names is not None and len(names) and list(names) != self.model.joint_names:
            raise CommandError("wrong_names", f"joint names {list(names)} do not match "
                                              f"{self.model.joint_names}")
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (n,):
            raise CommandError("wrong_size", f"expected {n} efforts, got {tau.size}")
        if not np.all(np.isfinite(tau)):
            raise CommandError("non_finite", f"non-finite effort {tau.tolist()}")
        return tau

    def check_contact(self, wrench: np.ndarray) -> np.ndarray:
        """The contact wrench (on the end effector) to apply: non-finite is refused (zero applied),
        a force beyond max_contact_force is clamped to it (counted)."""
        w = np.asarray(wrench, dtype=float)
        if w.shape == (6,):
            v = w.tolist()  # Python floats: the per-step check without numpy reductions
            if math.isfinite(sum(v)) or all(map(math.isfinite, v)):  # (the sum of finite values can overflow)
                f = math.hypot(v[0], v[1], v[2])
                if f > self.max_contact_force:
                    self.counters.clamped_wrenches += 1
                    w = w * (self.max_contact_force / f)
                return w
        self.counters.reject_wrench("non_finite" if w.shape == (6,) else "wrong_size")
        raise CommandError("bad_wrench", f"contact wrench refused: {w.tolist()}")

    def safe_torque(self) -> np.ndarray:
        """The safe hold: gravity compensation plus joint damping, τ = g(q) − D q̇, saturated."""
        tau = self.model.gravity(self.q) - self.safe_damping * self.qd
        return np.clip(tau, -self.effort_limit, self.effort_limit)

    def saturate(self, tau: np.ndarray) -> np.ndarray:
        if within_limits(tau.tolist(), self._limits):
            return tau  # the common case, without numpy masks
        over = np.abs(tau) > self.effort_limit
        if over.any():
            for i in np.nonzero(over)[0]:
                self.counters.saturation_events[i] += 1
            tau = np.clip(tau, -self.effort_limit, self.effort_limit)
        return tau

    def apply(self, tau: np.ndarray, contact_wrench: np.ndarray | None = None) -> None:
        """Hold τ (saturated) and the contact wrench for one period; advance k. Raises DivergenceError."""
        tau = self.saturate(tau)
        if contact_wrench is None or not any(contact_wrench.tolist()):  # free space, or a zero wrench (no -0.0)
            h_e, wrench = self._no_wrench, None
        else:
            h_e = wrench = -contact_wrench  # h_e = −(environment on ee)
        try:
            q, qd = self.integrator.step(self.q, self.qd, tau, wrench)
        except DivergenceError as exc:
            raise DivergenceError(f"the simulation diverged (control step {self.k} -> {self.k + 1})",
                                  step=exc.step, q=exc.q, qd=exc.qd) from None
        self.q, self.qd = q, qd
        self.effort = tau
        self.h_e = h_e
        self.k += 1
        self.counters.steps = self.k
        self._readings = self._measure()
