"""The arm's joints as a kinematic chain of URDF joints: what the URDF (rpr_sim.model.urdf) and the TF
tree (rpr_sim.nodes.tf) are both built from, so that the two cannot disagree."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rpr_interfaces.topics import BASE_FRAME

__all__ = ["EE_JOINT_SUFFIX", "JointSpec", "kinematic_chain"]

EE_JOINT_SUFFIX = "_joint"  # the fixed joint to the frame 'ee' is 'ee_joint'


@dataclass(frozen=True)
class JointSpec:
    """One joint of the URDF / one transform of the TF tree.

    ``rotation``/``translation``: the joint's placement in the parent link (the transform at q = 0);
    ``axis``: a unit vector in the child frame (zero for fixed joints); ``q_index``: its entry in q.
    """

    name: str
    type: str  # "revolute", "prismatic" or "fixed"
    parent: str
    child: str
    rotation: np.ndarray
    translation: np.ndarray
    axis: tuple[float, float, float] = (0.0, 0.0, 0.0)
    q_index: int = -1
    lower: float = 0.0
    upper: float = 0.0
    effort: float = 0.0
    velocity: float = 0.0

    def transform(self, q: Any = 0.0) -> np.ndarray:
        """The 4x4 parent -> child transform at joint value q."""
        T = np.eye(4)
        a = np.array(self.axis)
        if self.type == "revolute":
            c, s = math.cos(q), math.sin(q)
            K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
            T[:3, :3] = self.rotation @ (np.eye(3) + s * K + (1 - c) * (K @ K))
            T[:3, 3] = self.translation
        elif self.type == "prismatic":
            T[:3, :3] = self.rotation
            T[:3, 3] = self.translation + self.rotation @ (a * q)
        else:
            T[:3, :3] = self.rotation
            T[:3, 3] = self.translation
        return T


_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def kinematic_chain(model, base_frame: str = BASE_FRAME) -> list[JointSpec]:
    """The joints of a :class:`rpr_sim.model.RobotModel` as URDF joints, root first.

    Moving joints take their name from the model and their child link from the BODY frame on them
    (link1 ...); every other frame (the end effector 'ee') hangs off its joint's link by a fixed joint.
    """
    import pinocchio as pin

    pm = model.pin_model
    link_of = {0: base_frame}
    for f in pm.frames:
        if f.type == pin.FrameType.BODY and f.parentJoint > 0 and f.parentJoint not in link_of:
            link_of[f.parentJoint] = f.name
    chain: list[JointSpec] = []
    for j in range(1, pm.njoints):
        short = pm.joints[j].shortname()  # JointModelRZ, JointModelPX, ...
        kind = short[-2]
        if kind not in "RP" or short[-1] not in _AXES:
            raise ValueError(f"joint {pm.names[j]}: {short} is not a revolute or prismatic joint about x, y or z")
        M = pm.jointPlacements[j]
        k = pm.idx_qs[j]
        chain.append(JointSpec(
            name=pm.names[j], type="revolute" if kind == "R" else "prismatic",
            parent=link_of[pm.parents[j]], child=link_of.get(j, f"link{j}"),
            rotation=M.rotation.copy(), translation=M.translation.copy(), axis=_AXES[short[-1]], q_index=k,
            lower=float(pm.lowerPositionLimit[k]), upper=float(pm.upperPositionLimit[k]),
            effort=float(pm.effortLimit[pm.idx_vs[j]]), velocity=float(pm.velocityLimit[pm.idx_vs[j]])))
    for f in pm.frames:
        if f.type != pin.FrameType.BODY and f.parentJoint > 0:
            chain.append(JointSpec(name=f.name + EE_JOINT_SUFFIX, type="fixed", parent=link_of[f.parentJoint],
                                   child=f.name, rotation=f.placement.rotation.copy(),
                                   translation=f.placement.translation.copy()))
    return chain
