"""TF for the arm: what robot_state_publisher would broadcast for our URDF, computed from q. Pure.

The tree follows the arm's joints, with the URDF's names (:mod:`rpr_sim.model.urdf` builds its joints from
:func:`kinematic_chain` too, so the two cannot disagree)::

    base_link --joint1--> link1 --joint2--> link2 --joint3--> link3 --ee_joint (fixed)--> ee

Each moving joint's transform is its placement in the parent link times the joint's motion (a rotation
about, or a translation along, its axis); they go on ``/tf`` once per joint state. Fixed joints (the end
effector) go on ``/tf_static`` once. Composed from ``base_link``, they equal
:meth:`rpr_sim.model.RobotModel.frame_placements` (test_tf).

:class:`TfTree` computes them with a few float operations per joint (no Pinocchio call); the codec's
fixed layout (:class:`rpr_interfaces.wire.TransformsBytes`) gives the ``tf2_msgs/msg/TFMessage`` bytes, and
:class:`rpr_interfaces.wire.JointStateReader` reads the positions out of the raw JointStates the recorder
receives.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rpr_interfaces import wire as W
from rpr_interfaces.topics import BASE_FRAME, NS_PER_S, TF, TF_STATIC
from rpr_sim.model.chain import JointSpec, kinematic_chain
from rpr_sim.model.rotations import quaternion_from_matrix as _plant_quaternion

__all__ = ["TF", "TF_STATIC", "TF_TYPE", "JointSpec", "TfTree", "kinematic_chain"]

TF_TYPE = "tf2_msgs/msg/TFMessage"
_MAX_STAMP_NS = 2**31 * NS_PER_S  # a header stamp: int32 seconds


def _quaternion(R) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix, w >= 0 (rpr_sim.world.plant.quaternion_from_matrix, as a tuple)."""
    return tuple(float(x) for x in _plant_quaternion(np.asarray(R, dtype=float)))


def _qmul(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float, float]:
    """Hamilton product of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


class TfTree:
    """The arm's transforms from q, as values, TFMessage dicts or CDR bytes.

    ``transforms(q)`` -> [(parent, child, (x, y, z), (qx, qy, qz, qw))] for the moving joints;
    ``static_transforms()`` the same for the fixed ones. ``message``/``static_message`` give TFMessage
    dicts for :meth:`rpr_interfaces.bag.BagWriter.write_message`; ``encode``/``encode_static`` the CDR bytes
    for :meth:`rpr_interfaces.bag.BagWriter.write` (the fast path).
    """

    def __init__(self, model, base_frame: str = BASE_FRAME):
        self.base_frame = base_frame
        self.chain = kinematic_chain(model, base_frame)
        self.nq = int(model.nq)
        self.moving = [j for j in self.chain if j.type != "fixed"]
        self.fixed = [j for j in self.chain if j.type == "fixed"]
        self.frames = [base_frame, *(j.child for j in self.chain)]
        # per moving joint: (is_revolute, q index, translation, quaternion of the placement, and for a
        # revolute joint placement ⊗ (axis, 0), so that the rotation at q is cos(q/2) qp + sin(q/2) qa;
        # for a prismatic one R_placement axis, so that the translation at q is p + q R a)
        self._steps = []
        for j in self.moving:
            qp = _quaternion(j.rotation)
            p = tuple(float(x) for x in j.translation)
            if j.type == "revolute":
                self._steps.append((True, j.q_index, p, qp, _qmul(qp, (*j.axis, 0.0))))
            else:
                self._steps.append((False, j.q_index, p, qp, tuple(float(x) for x in j.rotation @ np.array(j.axis))))
        self._bytes = W.TransformsBytes([(j.parent, j.child) for j in self.moving])
        self._static_bytes = W.TransformsBytes([(j.parent, j.child) for j in self.fixed])
        self._read = W.JointStateReader()

    # --- values ---------------------------------------------------------------------------------
    def transforms(self, q) -> list[tuple[str, str, tuple[float, ...], tuple[float, ...]]]:
        poses = self._poses(q)
        return [(j.parent, j.child, pose[:3], pose[3:]) for j, pose in zip(self.moving, poses, strict=True)]

    def static_transforms(self) -> list[tuple[str, str, tuple[float, ...], tuple[float, ...]]]:
        return [(j.parent, j.child, tuple(float(x) for x in j.translation), _quaternion(j.rotation))
                for j in self.fixed]

    def _poses(self, q) -> list[tuple[float, ...]]:
        """Per moving joint: translation x, y, z and rotation x, y, z, w at q."""
        if len(q) != self.nq:
            raise ValueError(f"expected {self.nq} joint positions, got {len(q)}")
        out = []
        cos, sin = math.cos, math.sin
        for revolute, k, p, qp, ex in self._steps:
            v = float(q[k])
            if revolute:
                c, s = cos(0.5 * v), sin(0.5 * v)
                out.append((p[0], p[1], p[2], c * qp[0] + s * ex[0], c * qp[1] + s * ex[1], c * qp[2] + s * ex[2],
                            c * qp[3] + s * ex[3]))
            else:
                out.append((p[0] + v * ex[0], p[1] + v * ex[1], p[2] + v * ex[2], *qp))
        return out

    def placements(self, q) -> dict[str, np.ndarray]:
        """Every frame's 4x4 pose in the base frame, by composing the tree (what a TF listener gets)."""
        out = {self.base_frame: np.eye(4)}
        for j in self.chain:
            out[j.child] = out[j.parent] @ j.transform(0.0 if j.type == "fixed" else float(q[j.q_index]))
        return out

    # --- messages -------------------------------------------------------------------------------
    @staticmethod
    def _message(t_ns: int, items) -> dict[str, Any]:
        st = {"sec": t_ns // NS_PER_S, "nanosec": t_ns % NS_PER_S}
        return {"transforms": [{"header": {"stamp": st, "frame_id": parent}, "child_frame_id": child,
                                "transform": {"translation": p, "rotation": r}}
                               for parent, child, p, r in items]}

    def message(self, t_ns: int, q) -> dict[str, Any]:
        """The /tf TFMessage dict at stamp t_ns (plain-Python form of rpr_interfaces.wire)."""
        return self._message(t_ns, self.transforms(q))

    def static_message(self, t_ns: int = 0) -> dict[str, Any]:
        """The /tf_static TFMessage dict (the fixed joints)."""
        return self._message(t_ns, self.static_transforms())

    def encode(self, t_ns: int, q) -> bytes:
        """The /tf message's CDR bytes (== rpr_interfaces.wire.encode(TF_TYPE, self.message(t_ns, q))).
        The hot path of the recorder: about 2 µs for the 3 joints (q a tuple of floats)."""
        return self._bytes.pack(int(t_ns), self._poses(q))  # _poses checks len(q), so the count is right

    def block(self, t_ns: np.ndarray, q: np.ndarray) -> np.ndarray:
        """encode() for B stamps and (B, nq) positions at once: (B, size) uint8, row k byte for byte
        ``encode(t_ns[k], q[k])`` (the same float operations, column by column)."""
        q = np.asarray(q, dtype=float)
        n = len(t_ns)
        if q.shape != (n, self.nq):
            raise ValueError(f"expected {n} rows of {self.nq} joint positions, got shape {q.shape}")
        cos, sin = math.cos, math.sin
        poses = []
        for revolute, k, p, qp, ex in self._steps:
            v = q[:, k]
            if revolute:
                half = (0.5 * v).tolist()
                c = np.array([cos(x) for x in half])
                s = np.array([sin(x) for x in half])
                cols = [np.full(n, p[0]), np.full(n, p[1]), np.full(n, p[2]), c * qp[0] + s * ex[0],
                        c * qp[1] + s * ex[1], c * qp[2] + s * ex[2], c * qp[3] + s * ex[3]]
            else:
                cols = [p[0] + v * ex[0], p[1] + v * ex[1], p[2] + v * ex[2], *(np.full(n, x) for x in qp)]
            poses.append(np.column_stack(cols))
        return self._bytes.block(t_ns, np.stack(poses, axis=1) if poses else np.zeros((n, 0, 7)))

    def encode_static(self, t_ns: int = 0) -> bytes:
        return self._static_bytes(int(t_ns), [(*p, *r) for _, _, p, r in self.static_transforms()])

    def encode_from_joint_state(self, data: bytes) -> tuple[int, bytes]:
        """(stamp, /tf bytes) for a raw JointState CDR buffer: the recorder's per-message path. ValueError
        for a buffer that is no JointState, or whose stamp a /tf header cannot hold (before 0, or past
        2^31 s once its nanoseconds are carried into the seconds)."""
        t_ns, q = self._read(data)
        if not 0 <= t_ns < _MAX_STAMP_NS:
            raise ValueError(f"stamp {t_ns} ns is outside [0, 2^31 s)")
        return t_ns, self.encode(t_ns, q)
