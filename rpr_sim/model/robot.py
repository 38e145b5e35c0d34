"""The robot model: kinematics and dynamics of the report's arms, built on Pinocchio.

Conventions (also in the README):
- Joint variables are the report's: q1 (rad), q2 (m, the prismatic offset d = q2 + l2), q3 (rad).
- ``jacobian(q)`` is the geometric Jacobian at the end effector, rows [v; ω], in base axes
  (Pinocchio's LOCAL_WORLD_ALIGNED frame Jacobian).
- The orientation of the end effector is given as ZYZ Euler angles φ = (φ, θ, ψ),
  R = Rz(φ) Ry(θ) Rz(ψ) (Siciliano's choice); ``analytic_jacobian`` is [J_P; T(φ)⁻¹ J_O]. ZYZ is
  singular only where the end effector's z axis (joint 3's axis) is vertical, i.e. q1 = ±π/2; ZYX
  would be singular at the home pose, where the last link points up.
- ``wrench`` arguments are h_e = [f; μ], the wrench the end effector exerts ON the environment, in
  base axes, at the end-effector point, so that eq 2.3 reads B q̈ + C q̇ + F_v q̇ + F_s sgn(q̇) + g = τ − Jᵀ h_e.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from rpr_sim.model.config import ConfigError, Section, evaluate, load_yaml, resolve

__all__ = ["Payload", "RobotModel", "UnreachableError", "load_robot"]


#: rad (or m): the largest joint position an IK hint may hold
_MAX_HINT = 1e9


class UnreachableError(ValueError):
    """A Cartesian target that no configuration within the joint limits reaches."""


@dataclass
class DHRow:
    """One row of a standard DH table: A = Rz(theta) Tz(d) Tx(a) Rx(alpha)."""

    a: float
    alpha: float
    d: float
    theta: float
    joint: str  # "revolute", "prismatic" or "fixed"
    frame: str = ""

    def fixed_transform(self) -> pin.SE3:
        """The row's transform with the joint variable at zero (the offsets included)."""
        ct, st = math.cos(self.theta), math.sin(self.theta)
        ca, sa = math.cos(self.alpha), math.sin(self.alpha)
        R = np.array([[ct, -st * ca, st * sa], [st, ct * ca, -ct * sa], [0.0, sa, ca]])
        p = np.array([self.a * ct, self.a * st, self.d])
        return pin.SE3(R, p)


@dataclass
class RobotDescription:
    """What a robot YAML file says, validated."""

    name: str
    file: str
    kind: str  # "dh" or "pendulum"
    gravity: np.ndarray
    joint_names: list[str]
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    effort_limit: np.ndarray
    viscous_friction: np.ndarray
    coulomb_friction: np.ndarray
    coulomb_smoothing: float
    stop_stiffness: np.ndarray
    stop_damping: np.ndarray
    lengths: dict[str, float] = field(default_factory=dict)
    dh: list[DHRow] = field(default_factory=list)
    links: list[dict] = field(default_factory=list)
    ik: str = "none"
    pendulum: dict[str, float] = field(default_factory=dict)
    description: str = ""
    payload: Payload | None = None
    base: str = ""  # the robot file this one extends (``base:``), validated on its own first


@dataclass(frozen=True)
class Payload:
    """A rigid body fixed to the last link (a tool, a gripper, a load): its mass, its centre of mass in
    the end-effector frame, and its rotational inertia about that centre, in end-effector axes."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray
    name: str = "payload"


# --- parsing -----------------------------------------------------------------------------------

def _parse_dh_entry(s: Section, key: str, joint_symbols: list[str]) -> tuple[float, str | None]:
    """A DH entry: a constant, or q_i + constant with unit coefficient. Returns (offset, joint symbol)."""
    raw = s.raw(key)
    if isinstance(raw, bool) or not isinstance(raw, int | float | str):
        raise s.error(key, f"expected a number or an expression such as 'q2 + l2', got {raw!r}")
    if not isinstance(raw, str):
        return float(raw), None
    used = [q for q in joint_symbols if q in raw.replace("(", " ").replace(")", " ").replace("+", " ")
            .replace("-", " ").replace("*", " ").replace("/", " ").split()]
    base = {q: 0.0 for q in joint_symbols}
    try:
        offset = evaluate(raw, {**s.symbols, **base})
        if len(used) > 1:
            raise ValueError("at most one joint variable per row")
        if used:
            slope = evaluate(raw, {**s.symbols, **base, used[0]: 1.0}) - offset
            if abs(slope - 1.0) > 1e-12:
                raise ValueError(f"the joint variable {used[0]} must appear with coefficient 1")
    except ValueError as exc:
        raise s.error(key, str(exc)) from None
    return offset, (used[0] if used else None)


def _link_inertia(s: Section, mass: float, axis: np.ndarray, length: float) -> np.ndarray:
    """Rotational inertia about the COM of a hollow cylinder or a square bar along ``axis``."""
    shape = s.string("shape", choices=["hollow_cylinder", "bar", "tensor"])
    u = axis / np.linalg.norm(axis) if np.linalg.norm(axis) > 0 else np.array([0.0, 0.0, 1.0])
    P = np.outer(u, u)
    if shape == "hollow_cylinder":
        ro = s.number("outer_radius", min=0.0, exclusive_min=True)
        ri = s.number("inner_radius", min=0.0)
        if ri >= ro:
            raise s.error("inner_radius", f"expected less than outer_radius ({ro:g}), got {ri:g}")
        transverse = mass / 12.0 * (3.0 * (ro**2 + ri**2) + length**2)
        axial = mass / 2.0 * (ro**2 + ri**2)
    elif shape == "bar":
        w = s.number("width", min=0.0, exclusive_min=True)
        h = s.number("height", min=0.0, exclusive_min=True)
        if abs(w - h) > 1e-12:
            raise s.error("height", "only square bars are supported (width == height)")
        transverse = mass / 12.0 * (length**2 + w**2)
        axial = mass / 12.0 * (w**2 + h**2)
    else:
        I = np.array(s.matrix("matrix", shape=(3, 3)))
        s.done()
        if not np.allclose(I, I.T) or np.any(np.linalg.eigvalsh(I) <= 0):
            raise s.error("matrix", "expected a symmetric positive definite 3x3 inertia")
        return I
    s.done()
    return transverse * (np.eye(3) - P) + axial * P


def _check_inertia(s: Section, key: str, inertia: np.ndarray) -> None:
    """A physically valid rotational inertia about a COM: symmetric, positive definite, and its principal
    moments satisfy the triangle inequalities I_a <= I_b + I_c (a body's mass is distributed in space)."""
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.max(np.abs(inertia))))):
        raise s.error(key, f"expected a symmetric 3x3 inertia, got {inertia.tolist()}")
    moments = np.linalg.eigvalsh(inertia)
    if moments[0] <= 0:
        raise s.error(key, f"expected a positive definite inertia, its principal moments are {moments.tolist()}")
    if moments[2] > moments[0] + moments[1] + 1e-12 * moments[2]:
        raise s.error(key, f"the principal moments {moments.tolist()} break the triangle inequality "
                           "I_max <= I_a + I_b: no distribution of mass has them")


def _parse_payload(s: Section) -> Payload:
    """payload: {name, mass (kg), com (m, end-effector frame), inertia (kg m^2 about the COM, end-effector
    axes: a scalar, a diagonal of 3 or a 3x3 list of lists)}."""
    name = s.string("name", "payload")
    mass = s.number("mass", min=0.0, exclusive_min=True)
    com = np.array(s.vector("com", length=3))
    inertia = np.array(s.matrix("inertia", shape=(3, 3)))
    if not np.all(np.isfinite(inertia)):
        raise s.error("inertia", f"expected finite numbers, got {inertia.tolist()}")
    _check_inertia(s, "inertia", inertia)
    s.done()
    return Payload(mass=mass, com=com, inertia=0.5 * (inertia + inertia.T), name=name)


def _with_base(data: dict, path: Path) -> tuple[dict, str]:
    """``base: <robot>``: this file's keys over the base robot's (top level). The base is validated on its
    own first, so an error in it names its file; a base has no base itself."""
    if "base" not in data:
        return data, ""
    raw = data["base"]
    if not isinstance(raw, str) or not raw:
        raise ConfigError(f"expected a robot name or a path to a robot YAML, got {raw!r}", file=path, key="base")
    try:
        base_path = resolve(raw, "robots")
        if base_path.resolve() == path.resolve():
            raise ConfigError("a robot cannot be its own base", file=path, key="base")
        base_data = load_yaml(base_path)
        if "base" in base_data:
            raise ConfigError(f"the base robot {base_path} has a base itself (one level only)", file=path,
                              key="base")
        RobotModel(parse_robot(base_path))  # its links too (they are read when the model is built)
    except ConfigError as exc:
        raise ConfigError(f"base: {exc}", file=path, key="base") from None
    return {**base_data, **{k: v for k, v in data.items() if k != "base"}}, str(base_path)


def _joint_vectors(j: Section, n: int) -> dict[str, np.ndarray]:
    out = {
        "lower": np.array(j.vector("position_lower", length=n)),
        "upper": np.array(j.vector("position_upper", length=n)),
        "velocity_limit": np.array(j.vector("velocity_limit", length=n, min=0.0)),
        "effort_limit": np.array(j.vector("effort_limit", length=n, min=0.0)),
        "viscous_friction": np.array(j.vector("viscous_friction", [0.0] * n, length=n, min=0.0)),
        "coulomb_friction": np.array(j.vector("coulomb_friction", [0.0] * n, length=n, min=0.0)),
        "stop_stiffness": np.array(j.vector("stop_stiffness", [0.0] * n, length=n, min=0.0)),
        "stop_damping": np.array(j.vector("stop_damping", [0.0] * n, length=n, min=0.0)),
    }
    bad = np.nonzero(out["lower"] >= out["upper"])[0]
    if bad.size:
        raise j.error("position_upper", f"expected upper > lower on every joint (joint {bad[0] + 1})")
    return out


def parse_robot(path: str | os.PathLike) -> RobotDescription:
    """Read and validate a robot YAML file. Raises ConfigError naming the file and the key."""
    path = Path(path)
    data, base = _with_base(load_yaml(path), path)
    s = Section(data, file=path)
    name = s.string("name")
    description = s.string("description", "")
    kind = s.string("type", "dh", choices=["dh", "pendulum"])
    gravity = np.array(s.vector("gravity", length=3))
    j = s.section("joints")
    if kind == "pendulum":
        names_raw = j.raw("names")
        if not isinstance(names_raw, list) or not all(isinstance(x, str) for x in names_raw):
            raise j.error("names", f"expected a list of joint names, got {names_raw!r}")
        names = names_raw
        if len(names) != 1:
            raise j.error("names", "a pendulum has exactly one joint")
        vec = _joint_vectors(j, 1)
        coulomb_smoothing = j.number("coulomb_smoothing", 0.0, min=0.0)
        j.done()
        pend = {
            "inertia": s.number("inertia", min=0.0, exclusive_min=True),
            "gravity_torque": s.number("gravity_torque"),
            "mass": s.number("mass", min=0.0, exclusive_min=True),
            "length": s.number("length", min=0.0, exclusive_min=True),
        }
        viscous = s.number("viscous_friction", 0.0, min=0.0)
        vec["viscous_friction"] = np.array([viscous])
        g = float(np.linalg.norm(gravity))
        c = -pend["gravity_torque"] / (pend["mass"] * g) if g > 0 else 0.0
        if pend["inertia"] - pend["mass"] * c * c <= 0:
            raise s.error("inertia", f"expected more than m c^2 = {pend['mass'] * c * c:g} (c = -G/(m g))")
        pend["com"] = c
        s.done()
        return RobotDescription(name=name, file=str(path), kind=kind, gravity=gravity, joint_names=names,
                                coulomb_smoothing=coulomb_smoothing, pendulum=pend,
                                description=description, **vec)

    lengths_s = s.section("lengths", {})
    lengths = {k: lengths_s.number(k, min=0.0) for k in list(lengths_s.data)}
    lengths_s.done()
    s.symbols = dict(lengths)
    rows_s = s.sections("dh")
    if len(rows_s) < 2:
        raise s.error("dh", "expected at least two rows")
    names_raw = j.raw("names")
    if not isinstance(names_raw, list) or not all(isinstance(x, str) for x in names_raw):
        raise j.error("names", f"expected a list of joint names, got {names_raw!r}")
    n = len(names_raw)
    symbols = [f"q{i + 1}" for i in range(n)]
    rows: list[DHRow] = []
    seen: list[str] = []
    for r in rows_s:
        a = r.number("a")
        alpha = r.number("alpha")
        d, qd = _parse_dh_entry(r, "d", symbols)
        theta, qt = _parse_dh_entry(r, "theta", symbols)
        frame = r.string("frame", "")
        r.done()
        if qd and qt:
            raise r.error("theta", "a row has one joint variable, in theta or in d, not both")
        q = qd or qt
        if q:
            if q in seen:
                raise r.error("theta" if qt else "d", f"joint variable {q} appears twice")
            if q != symbols[len(seen)]:
                raise r.error("theta" if qt else "d", f"expected {symbols[len(seen)]} next, got {q}")
            seen.append(q)
        rows.append(DHRow(a=a, alpha=alpha, d=d, theta=theta, frame=frame,
                          joint="revolute" if qt else ("prismatic" if qd else "fixed")))
    if len(seen) != n:
        raise s.error("dh", f"the table has {len(seen)} joint variables but joints.names lists {n}")
    links_s = s.sections("links")
    if len(links_s) != n:
        raise s.error("links", f"expected {n} links (one per joint), got {len(links_s)}")
    vec = _joint_vectors(j, n)
    coulomb_smoothing = j.number("coulomb_smoothing", 0.0, min=0.0)
    j.done()
    links = [{"section": ls} for ls in links_s]
    ik = s.string("ik", "none", choices=["none", "rpr_closed_form"])
    if ik == "rpr_closed_form":
        missing = [k for k in ("l0", "l1", "l2", "l3") if k not in lengths]
        if missing:
            raise s.error("lengths", f"rpr_closed_form IK needs l0..l3; missing {', '.join(missing)}")
    payload = _parse_payload(s.section("payload")) if s.has("payload") else None
    s.done()
    return RobotDescription(name=name, file=str(path), kind=kind, gravity=gravity,
                            joint_names=list(names_raw), coulomb_smoothing=coulomb_smoothing,
                            lengths=lengths, dh=rows, links=links, ik=ik, description=description,
                            payload=payload, base=base, **vec)


# --- building the Pinocchio model ----------------------------------------------------------------

def _build_dh(desc: RobotDescription) -> tuple[pin.Model, list[pin.SE3]]:
    """A Pinocchio chain from the DH table. Returns the model and the DH frame placements per body."""
    model = pin.Model()
    model.name = desc.name
    model.gravity = pin.Motion(desc.gravity, np.zeros(3))
    parent = 0
    pending = pin.SE3.Identity()  # the fixed part accumulated since the last joint
    placements: list[pin.SE3] = []  # each joint's placement in its parent's frame
    for row in desc.dh:
        if row.joint == "fixed":
            pending = pending * row.fixed_transform()
            continue
        k = len(placements)
        jmodel = pin.JointModelRZ() if row.joint == "revolute" else pin.JointModelPZ()
        parent = model.addJoint(parent, jmodel, pending, desc.joint_names[k],
                                np.array([desc.effort_limit[k]]), np.array([desc.velocity_limit[k]]),
                                np.array([desc.lower[k]]), np.array([desc.upper[k]]))
        placements.append(pending)
        # the joint motion first, then Rz(theta0) Tz(d0) Tx(a) Rx(alpha) leads to the next joint
        pending = row.fixed_transform()
    ee_placement = pending
    tips = [*placements[1:], ee_placement]  # where each body ends, in its own frame
    for k, jid in enumerate(range(1, model.njoints)):
        ls: Section = desc.links[k]["section"]
        name = ls.string("name", f"link{k + 1}")
        mass = ls.number("mass", min=0.0, exclusive_min=True)
        tip = tips[k].translation.copy()  # the next joint (or the end effector) in this body's frame
        com_raw = ls.raw("com", "middle")
        if com_raw == "middle":
            com = 0.5 * tip
        else:
            com = np.array(ls.vector("com", length=3))
        inertia = _link_inertia(ls.section("inertia"), mass, tip, float(np.linalg.norm(tip)))
        ls.done()
        model.appendBodyToJoint(jid, pin.Inertia(mass, com, inertia), pin.SE3.Identity())
        model.addFrame(pin.Frame(name, jid, 0, pin.SE3.Identity(), pin.FrameType.BODY))
    if desc.payload is not None:  # fixed to the last body at the end effector: its inertia adds to that body's
        p = desc.payload
        model.appendBodyToJoint(model.njoints - 1, pin.Inertia(p.mass, p.com, p.inertia), ee_placement)
    model.addFrame(pin.Frame("ee", model.njoints - 1, 0, ee_placement, pin.FrameType.OP_FRAME))
    return model, placements


def _build_pendulum(desc: RobotDescription) -> pin.Model:
    """A revolute joint about x at the origin; its COM c above the pivot gives g(q) = G sin q."""
    p = desc.pendulum
    model = pin.Model()
    model.name = desc.name
    model.gravity = pin.Motion(desc.gravity, np.zeros(3))
    jid = model.addJoint(0, pin.JointModelRX(), pin.SE3.Identity(), desc.joint_names[0],
                         desc.effort_limit, desc.velocity_limit, desc.lower, desc.upper)
    m, c = p["mass"], p["com"]
    I_com = np.diag([p["inertia"] - m * c * c, 1e-3, 1e-3])
    model.appendBodyToJoint(jid, pin.Inertia(m, np.array([0.0, 0.0, c]), I_com), pin.SE3.Identity())
    model.addFrame(pin.Frame("link1", jid, 0, pin.SE3.Identity(), pin.FrameType.BODY))
    ee = pin.SE3(np.eye(3), np.array([0.0, 0.0, p["length"]]))
    model.addFrame(pin.Frame("ee", jid, 0, ee, pin.FrameType.OP_FRAME))
    return model


# --- the model -----------------------------------------------------------------------------------

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def euler_zyz(R: np.ndarray) -> np.ndarray:
    """ZYZ Euler angles (φ, θ, ψ), R = Rz(φ) Ry(θ) Rz(ψ), with θ in [0, π]; singular at θ = 0, π."""
    theta = math.atan2(math.hypot(R[0, 2], R[1, 2]), R[2, 2])
    if math.sin(theta) < 1e-12:  # the representation singularity: put all rotation in φ
        return np.array([math.atan2(R[1, 0], R[0, 0]) if R[2, 2] > 0 else math.atan2(-R[1, 0], -R[0, 0]),
                         theta, 0.0])
    return np.array([math.atan2(R[1, 2], R[0, 2]), theta, math.atan2(R[2, 1], -R[2, 0])])


def euler_zyz_rate_matrix(phi: np.ndarray) -> np.ndarray:
    """T(φ) with ω = T(φ) φ̇ for ZYZ angles (Siciliano eq 3.64)."""
    a, b = phi[0], phi[1]
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    return np.array([[0.0, -sa, ca * sb], [0.0, ca, sa * sb], [1.0, 0.0, cb]])


def within_limits(x: list[float], limit: list[float]) -> bool:
    """|x_i| <= limit_i for every i (False for NaN), on Python floats; unrolled for three joints."""
    if len(x) == 3 and len(limit) == 3:
        return -limit[0] <= x[0] <= limit[0] and -limit[1] <= x[1] <= limit[1] and -limit[2] <= x[2] <= limit[2]
    return len(x) == len(limit) and all(-lim <= v <= lim for v, lim in zip(x, limit, strict=True))


class RobotModel:
    """Kinematics and dynamics of one arm. Every method is a thin layer over Pinocchio."""

    def __init__(self, desc: RobotDescription):
        self.description = desc
        self.name = desc.name
        if desc.kind == "pendulum":
            self.pin_model = _build_pendulum(desc)
        else:
            self.pin_model, _ = _build_dh(desc)
        self.data = self.pin_model.createData()
        self.nq = self.pin_model.nq
        self.joint_names = list(desc.joint_names)
        self.joint_types = ["revolute" if "R" in self.pin_model.joints[i].shortname()[-2:] else "prismatic"
                            for i in range(1, self.pin_model.njoints)]
        self.lower = desc.lower.copy()
        self.upper = desc.upper.copy()
        self.velocity_limit = desc.velocity_limit.copy()
        self.effort_limit = desc.effort_limit.copy()
        self.gravity_vector = desc.gravity.copy()
        self.viscous_friction = desc.viscous_friction.copy()
        self.coulomb_friction = desc.coulomb_friction.copy()
        self.coulomb_smoothing = desc.coulomb_smoothing
        self.stop_stiffness = desc.stop_stiffness.copy()
        self.stop_damping = desc.stop_damping.copy()
        self.lengths = dict(desc.lengths)
        self.ee_frame = self.pin_model.getFrameId("ee")
        self._has_friction = bool(np.any(self.viscous_friction) or np.any(self.coulomb_friction))
        self._has_stops = bool(np.any(self.stop_stiffness) or np.any(self.stop_damping))
        self._lower_list, self._upper_list = self.lower.tolist(), self.upper.tolist()
        self._zero = np.zeros(self.nq)
        self._fext = [pin.Force.Zero() for _ in range(self.pin_model.njoints)]
        self._frame_names = [(i, f.name) for i, f in enumerate(self.pin_model.frames) if i > 0]
        self._ee_joint = self.pin_model.frames[self.ee_frame].parentJoint

    # --- kinematics ---------------------------------------------------------------------------
    def fk(self, q: np.ndarray) -> np.ndarray:
        """The end-effector pose in the base frame, 4x4 homogeneous (eq 1.1 for its position)."""
        pin.framesForwardKinematics(self.pin_model, self.data, q)
        return self.data.oMf[self.ee_frame].homogeneous

    def ee_position(self, q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(self.pin_model, self.data, q)
        return self.data.oMf[self.ee_frame].translation.copy()

    def ee_pose(self, q: np.ndarray) -> np.ndarray:
        """[x, y, z, φ, θ, ψ] (ZYZ Euler angles) of the end effector."""
        T = self.fk(q)
        return np.concatenate([T[:3, 3], euler_zyz(T[:3, :3])])

    def frame_placements(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """4x4 poses in the base frame of every body frame and the end effector (for TF)."""
        pin.framesForwardKinematics(self.pin_model, self.data, q)
        oMf = self.data.oMf
        return {name: oMf[i].homogeneous for i, name in self._frame_names}  # homogeneous is a fresh array

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian at the end effector, 6 x n, rows [v; ω], base axes."""
        return pin.computeFrameJacobian(self.pin_model, self.data, q, self.ee_frame, LWA)

    def analytic_jacobian(self, q: np.ndarray) -> np.ndarray:
        """[J_P; T(φ)⁻¹ J_O] for ZYZ Euler angles φ. Singular where θ = 0 or π (q1 = ±π/2)."""
        J = pin.computeFrameJacobian(self.pin_model, self.data, q, self.ee_frame, LWA)
        phi = euler_zyz(self.data.oMf[self.ee_frame].rotation)
        JA = J.copy()
        JA[3:] = np.linalg.solve(euler_zyz_rate_matrix(phi), J[3:])
        return JA

    def position_jacobian(self, q: np.ndarray) -> np.ndarray:
        """The first three rows of the Jacobian (the task the report controls: position)."""
        return pin.computeFrameJacobian(self.pin_model, self.data, q, self.ee_frame, LWA)[:3]

    def jdot_qdot(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """J̇(q, q̇) q̇: the end effector's classical acceleration at q̈ = 0, [linear; angular], base axes."""
        pin.forwardKinematics(self.pin_model, self.data, q, qd, self._zero)
        return pin.getFrameClassicalAcceleration(self.pin_model, self.data, self.ee_frame, LWA).vector

    def ee_transform_and_twist(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """fk(q) and ee_velocity(q, qd) from one kinematics pass (the same bits as the two calls)."""
        pin.forwardKinematics(self.pin_model, self.data, q, qd)
        pin.updateFramePlacement(self.pin_model, self.data, self.ee_frame)
        return (self.data.oMf[self.ee_frame].homogeneous,
                pin.getFrameVelocity(self.pin_model, self.data, self.ee_frame, LWA).vector)

    def ee_velocity(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The end-effector twist [v; ω], base axes."""
        pin.forwardKinematics(self.pin_model, self.data, q, qd)
        return pin.getFrameVelocity(self.pin_model, self.data, self.ee_frame, LWA).vector

    def manipulability(self, q: np.ndarray) -> float:
        """Yoshikawa's measure sqrt(det(J_P J_Pᵀ)) of the position Jacobian."""
        Jp = np.asarray(self.position_jacobian(q)).reshape(3, -1)
        JJ = Jp.T @ Jp if Jp.shape[1] < 3 else Jp @ Jp.T  # fewer joints than 3 (the pendulum): det(J_Pᵀ J_P)
        return float(math.sqrt(max(np.linalg.det(JJ), 0.0)))

    # --- inverse kinematics (section 1.2, with its errata fixed) -------------------------------
    def ik_all(self, p: np.ndarray) -> list[np.ndarray]:
        """Every closed-form solution for the position p, ignoring joint limits (q1 wrapped to [-π, π]).

        Branches: θ2 = asin(-y/l3) or π - θ2, and M = ±sqrt(x² + (z-l0)² - l1²). θ0 uses atan2
        (the report's arctan is wrong by π whenever its denominator is negative).
        """
        if self.description.ik != "rpr_closed_form":
            raise UnreachableError(f"robot '{self.name}' has no closed-form inverse kinematics")
        L = self.lengths
        l0, l1, l2, l3 = L["l0"], L["l1"], L["l2"], L["l3"]
        x, y, z = (float(v) for v in p)
        s3 = -y / l3
        if abs(s3) > 1.0 + 1e-12:
            raise UnreachableError(f"|y| = {abs(y):.4g} m exceeds l3 = {l3:.4g} m")
        s3 = max(-1.0, min(1.0, s3))
        zz = z - l0
        r2 = x * x + zz * zz - l1 * l1
        if r2 < -1e-12:
            raise UnreachableError(
                f"the point is {math.sqrt(x * x + zz * zz):.4g} m from the shoulder axis, inside the "
                f"l1 = {l1:.4g} m circle no prismatic extension reaches")
        M_abs = math.sqrt(max(r2, 0.0))
        out: list[np.ndarray] = []
        t2a = math.asin(s3)
        for t2 in (t2a, math.pi - t2a if t2a >= 0 else -math.pi - t2a):
            for M in (M_abs, -M_abs):
                d1 = M - l2 - l3 * math.cos(t2)
                t0 = math.atan2(l1 * zz - M * x, l1 * x + M * zz)
                q = np.array([t0, d1, t2])
                if not any(np.allclose(q, o, atol=1e-12) for o in out):
                    out.append(q)
        return out

    def ik(self, p: np.ndarray, q_hint: np.ndarray | None = None) -> np.ndarray:
        """The solution within the joint limits closest to q_hint (or to the middle of the limits).

        Revolute joints may be shifted by 2π to fall inside their limits. Raises UnreachableError
        with the reason when no branch is within the limits.
        """
        p = np.asarray(p, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise UnreachableError(f"expected a finite 3-vector, got {p!r}")
        hint = 0.5 * (self.lower + self.upper) if q_hint is None else np.asarray(q_hint, dtype=float)
        if hint.shape != (self.nq,) or not np.all(np.abs(hint) <= _MAX_HINT):  # NaN fails too
            # beyond ~1e15 rad a 2π shift is lost in the rounding and the shifts below never end
            raise UnreachableError(f"q_hint: expected {self.nq} joint positions within ±{_MAX_HINT:g}, "
                                   f"got {hint.tolist()}")
        best, best_cost, rejected = None, math.inf, []
        for q in self.ik_all(p):
            q = q.copy()
            for i, kind in enumerate(self.joint_types):
                if kind == "revolute":  # the 2π shift nearest the hint
                    q[i] += 2 * math.pi * round((hint[i] - q[i]) / (2 * math.pi))
                    while q[i] > self.upper[i] and q[i] - 2 * math.pi >= self.lower[i]:
                        q[i] -= 2 * math.pi
                    while q[i] < self.lower[i] and q[i] + 2 * math.pi <= self.upper[i]:
                        q[i] += 2 * math.pi
            bad = [i for i in range(self.nq) if not self.lower[i] - 1e-9 <= q[i] <= self.upper[i] + 1e-9]
            if bad:
                i = bad[0]
                rejected.append(f"{self.joint_names[i]}={q[i]:.4g} outside "
                                f"[{self.lower[i]:.4g}, {self.upper[i]:.4g}]")
                continue
            cost = float(np.sum((q - hint) ** 2))
            if cost < best_cost:
                best, best_cost = q, cost
        if best is None:
            raise UnreachableError(f"no inverse-kinematics branch for p = {np.round(p, 4).tolist()} is within "
                                   f"the joint limits ({'; '.join(rejected)})")
        return best

    # --- dynamics (section 2) -----------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """B(q), symmetric positive definite (eq 2.1)."""
        # pin 4's bindings return a new array (a copy of data.M, data.g, data.tau, ...), never a view, so
        # the wrappers below do not copy again (test_dynamics checks it); crba's B is symmetric
        return pin.crba(self.pin_model, self.data, q)

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, q̇) with Ḃ - 2C skew-symmetric (Pinocchio's computeCoriolisMatrix)."""
        return pin.computeCoriolisMatrix(self.pin_model, self.data, q, qd)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q) = ∂U/∂q (eq 2.2)."""
        return pin.computeGeneralizedGravity(self.pin_model, self.data, q)

    def friction(self, qd: np.ndarray) -> np.ndarray:
        """F_v q̇ + F_s sgn(q̇); sgn is tanh(q̇/v_s) when coulomb_smoothing v_s > 0."""
        if not self._has_friction:
            return np.zeros(self.nq)
        if self.coulomb_smoothing > 0:
            sgn = np.tanh(qd / self.coulomb_smoothing)
        else:
            sgn = np.sign(qd)
        return self.viscous_friction * qd + self.coulomb_friction * sgn

    def nonlinear_effects(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """n(q, q̇) = C q̇ + g (friction not included)."""
        return pin.nonLinearEffects(self.pin_model, self.data, q, qd)

    def wrench_torque(self, q: np.ndarray, wrench: np.ndarray) -> np.ndarray:
        """Jᵀ(q) h_e: the joint torques that balance the end-effector wrench h_e (eq 2.3).

        inverse_dynamics and forward_dynamics apply h_e this way: one frame Jacobian (~2 µs). It equals
        passing −h_e to Pinocchio's rnea/aba as a per-joint external force (``external_forces``, ~25 µs
        through the Python bindings); test_dynamics checks the two agree.
        """
        J = pin.computeFrameJacobian(self.pin_model, self.data, q, self.ee_frame, LWA)
        return J.T @ np.asarray(wrench, dtype=float)[:6]

    def external_forces(self, q: np.ndarray, wrench: np.ndarray) -> list[pin.Force]:
        """−h_e (what the environment applies) as Pinocchio's per-joint force list (last joint's frame)."""
        m, d = self.pin_model, self.data
        pin.forwardKinematics(m, d, q)
        pin.updateFramePlacement(m, d, self.ee_frame)
        px, py, pz = d.oMf[self.ee_frame].translation
        fx, fy, fz = -float(wrench[0]), -float(wrench[1]), -float(wrench[2])
        mx, my, mz = -float(wrench[3]), -float(wrench[4]), -float(wrench[5])
        # the moment about the base origin: μ + p × f (written out: np.cross costs ~10 µs here)
        world = pin.Force(np.array([fx, fy, fz]),
                          np.array([mx + py * fz - pz * fy, my + pz * fx - px * fz, mz + px * fy - py * fx]))
        self._fext[self._ee_joint] = d.oMi[self._ee_joint].actInv(world)  # every other entry stays zero
        return self._fext

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                         wrench: np.ndarray | None = None) -> np.ndarray:
        """τ = B q̈ + C q̇ + F_v q̇ + F_s sgn(q̇) + g + Jᵀ h_e (eq 2.3), by Newton-Euler (RNEA)."""
        tau = pin.rnea(self.pin_model, self.data, q, qd, qdd)
        if wrench is not None:
            tau += self.wrench_torque(q, wrench)
        if self._has_friction:
            tau += self.friction(qd)
        return tau

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                         wrench: np.ndarray | None = None) -> np.ndarray:
        """q̈ = B⁻¹(τ − Jᵀh_e − C q̇ − F_v q̇ − F_s sgn(q̇) − g) (eq 2.4, corrected), by ABA."""
        if self._has_friction:
            tau = tau - self.friction(qd)
        if wrench is not None:
            tau = tau - self.wrench_torque(q, wrench)
        return pin.aba(self.pin_model, self.data, q, qd, tau)

    def joint_stop_torque(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The end stops: a unilateral spring-damper beyond each limit that has one (zero inside)."""
        if not self._has_stops:
            return self._zero.copy()
        if all(lo <= x <= hi for x, lo, hi in zip(q.tolist(), self._lower_list, self._upper_list, strict=True)):
            return self._zero.copy()  # inside every stroke: the common case, without numpy masks
        over = q - self.upper
        under = q - self.lower
        tau = np.zeros(self.nq)
        hi = over > 0
        lo = under < 0
        tau[hi] = np.minimum(-self.stop_stiffness[hi] * over[hi] - self.stop_damping[hi] * qd[hi], 0.0)
        tau[lo] = np.maximum(-self.stop_stiffness[lo] * under[lo] - self.stop_damping[lo] * qd[lo], 0.0)
        return tau

    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """T = ½ q̇ᵀ B(q) q̇ (eq 2.1)."""
        return float(pin.computeKineticEnergy(self.pin_model, self.data, q, qd))

    def potential_energy(self, q: np.ndarray) -> float:
        """U = −Σ m g₀ᵀ p_COM (eq 2.2), zero at the base origin."""
        return float(pin.computePotentialEnergy(self.pin_model, self.data, q))

    # --- the Slotine-Li regressor (section 3.3) ------------------------------------------------
    def parameters(self) -> np.ndarray:
        """θ with Y(q, q̇, q̇_r, q̈_r) θ = B q̈_r + C(q, q̇) q̇_r + F_v q̇_r + g.

        A pendulum: [I, F, G] (the report's). A DH arm: 10 inertial parameters per body in its joint
        frame (m, m c, and the inertia about the joint origin: Ixx Ixy Iyy Ixz Iyz Izz), then F_v per joint.
        """
        if self.description.kind == "pendulum":
            p = self.description.pendulum
            return np.array([p["inertia"], self.viscous_friction[0], p["gravity_torque"]])
        inertial = [self.pin_model.inertias[i].toDynamicParameters() for i in range(1, self.pin_model.njoints)]
        return np.concatenate([*inertial, self.viscous_friction])

    def parameter_names(self) -> list[str]:
        if self.description.kind == "pendulum":
            return ["I", "F", "G"]
        names = []
        for k in range(self.nq):
            names += [f"{n}_{k + 1}" for n in ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")]
        return names + [f"Fv_{k + 1}" for k in range(self.nq)]

    def regressor(self, q: np.ndarray, qd: np.ndarray, qd_r: np.ndarray, qdd_r: np.ndarray) -> np.ndarray:
        """Y(q, q̇, q̇_r, q̈_r): n x len(θ), with Y θ = B q̈_r + C(q, q̇) q̇_r + F_v q̇_r + g.

        The Coriolis term multiplies q̇_r, not q̇ (Slotine-Li), so computeJointTorqueRegressor alone is
        not it: its velocity part is polarised, using that C(q, a) b = C(q, b) a for the Christoffel C,
        which is the C this model uses (see test_dynamics).
        """
        if self.description.kind == "pendulum":
            return np.array([[qdd_r[0], qd_r[0], math.sin(q[0])]])
        m, d = self.pin_model, self.data
        reg = pin.computeJointTorqueRegressor
        z = self._zero
        Y = reg(m, d, q, z, qdd_r).copy()                      # B q̈_r + g
        Y += 0.5 * (reg(m, d, q, qd + qd_r, z) - reg(m, d, q, qd, z) - reg(m, d, q, qd_r, z)
                    + reg(m, d, q, z, z))                       # C(q, q̇) q̇_r by polarisation
        return np.hstack([Y, np.diag(qd_r)])

    def with_parameters(self, theta: np.ndarray) -> RobotModel:
        """A copy of this model with the regressor parameters θ (for a wrong-model controller)."""
        other = RobotModel(self.description)
        theta = np.asarray(theta, dtype=float)
        if theta.shape != self.parameters().shape:
            raise ValueError(f"expected {self.parameters().size} parameters, got {theta.size}")
        if self.description.kind == "pendulum":
            raise ValueError("use scaled pendulum parameters through its YAML instead")
        for k in range(self.nq):
            other.pin_model.inertias[k + 1] = pin.Inertia.FromDynamicParameters(theta[10 * k:10 * k + 10])
        other.viscous_friction = theta[10 * self.nq:].copy()
        other._has_friction = bool(np.any(other.viscous_friction) or np.any(other.coulomb_friction))
        other.data = other.pin_model.createData()
        return other


_CACHE: dict[str, RobotDescription] = {}
_BASE_MTIME: dict[str, int] = {}  # a cached robot with a base -> its base's mtime when it was read


def load_robot(name_or_path: str | os.PathLike) -> RobotModel:
    """Load a robot by name (config/robots/<name>.yaml) or by path. Raises ConfigError."""
    path = resolve(name_or_path, "robots")
    key = f"{Path(path).resolve()}:{Path(path).stat().st_mtime_ns}"  # an edited file is read again
    desc = _CACHE.get(key)
    if desc is not None and desc.base and _BASE_MTIME.get(key) != _mtime(desc.base):
        desc = None  # its base was edited
    if desc is None:
        desc = _CACHE[key] = parse_robot(path)
        if desc.base:
            _BASE_MTIME[key] = _mtime(desc.base)
    return RobotModel(desc)


def _mtime(path: str) -> int:
    try:
        return Path(path).stat().st_mtime_ns
    except OSError:
        return -1


__all__ += ["ConfigError", "parse_robot"]
