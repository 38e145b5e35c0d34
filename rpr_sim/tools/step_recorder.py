"""core_loop's bag: every step's messages, encoded in blocks of steps with numpy. Pure (no rclpy).

A step of a run publishes the same topics with the same layout every time (fixed joint names,
frames, labels and vector lengths), so a block of B steps is B rows of one record layout. The
recorder keeps each step's numbers (a few references, no encoding), and every ``block_steps`` steps
writes them as whole MCAP records at once (the ``block`` methods of :mod:`rpr_interfaces.wire` and
:class:`rpr_sim.nodes.tf.TfTree`, then :meth:`rpr_interfaces.bag.BagWriter.write_steps`). A step that differs
(plant diagnostics every DIAGNOSTICS_EVERY steps, controller markers, a new set of labels) ends the
block and is encoded alone by :meth:`StepRecorder.step_messages`, the per-step reference. Both give
the same bag, byte for byte (test_step_recorder).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rpr_interfaces import topics as T
from rpr_interfaces import wire as W
from rpr_interfaces.bag import BagWriter
from rpr_sim.model.rotations import quaternions_from_matrices
from rpr_sim.world.plant import PlantOutputs

CART_T = T.TOPICS[T.CARTESIAN_REFERENCE].type
DEFAULT_BLOCK_STEPS = 500


class StepRecorder:
    """Writes one run's per-step topics to ``writer`` (whose topics are added already).

    ``record(...)`` once per step, in step order; ``extras`` are (topic, bytes) of that step that not
    every step has, each with its place: "after_plant" (after /ee_wrench) or "last". ``close()``
    writes what is buffered. ``block_steps = 1`` encodes every step alone (the reference path).
    """

    def __init__(self, writer: BagWriter, model: Any, tf: Any, *, block_steps: int = DEFAULT_BLOCK_STEPS):
        if block_steps < 1:
            raise ValueError(f"block_steps must be >= 1, got {block_steps}")
        self.writer = writer
        self.model = model
        self.block_steps = int(block_steps)
        names, nq = model.joint_names, model.nq
        self.tf = tf
        self.js = W.JointStateBytes(names, nq, nq, nq)  # the bytes the nodes publish (wire.py)
        self.cmd = W.JointStateBytes(names, 0, 0, nq)
        self.ref = W.JointReferenceBytes(names)
        self.pose, self.six, self.state = W.PoseBytes(), W.SixBytes(), W.LabelledValuesBytes()
        self.counts: dict[str, int] = {}
        self._rows: list[tuple[Any, ...]] = []
        self._extras: dict[int, list[tuple[str, str, bytes]]] = {}  # row -> its extras
        self._labels: list[str] | None = None
        self._kinds: tuple[str, ...] = ()
        self._contact: bool = False

    # --- per step ---------------------------------------------------------------------------------
    def record(self, o: PlantOutputs, sampled: dict[str, tuple], contact_w: np.ndarray | None, tau: np.ndarray,
               labels: list[str], values: np.ndarray, extras: list[tuple[str, str, bytes]] | None = None) -> None:
        """Step ``o.k``: the plant's outputs, the references sampled (kind -> (p, v, a)), the contact
        wrench (or None), the command and the controller's labelled values."""
        row = (o, sampled, contact_w, tau, values)
        kinds = tuple(sampled)
        if self.block_steps == 1:
            self._write_alone(row, labels, extras or [])
            return
        if self._rows and (labels != self._labels or kinds != self._kinds or (contact_w is not None) != self._contact):
            self.flush()
        if not self._rows:
            self._labels, self._kinds, self._contact = list(labels), kinds, contact_w is not None
        if extras:
            self._extras[len(self._rows)] = extras
        self._rows.append(row)
        if len(self._rows) >= self.block_steps:
            self.flush()

    def step_messages(self, row: tuple[Any, ...], labels: list[str],
                      extras: list[tuple[str, str, bytes]]) -> list[tuple[str, bytes]]:
        """One step's messages, in publication order, encoded one by one (the reference)."""
        o, sampled, contact_w, tau, values = row
        t_ns = o.t_ns
        msgs = [(T.CLOCK, W.clock_bytes(t_ns)), (T.JOINT_STATES, self.js(t_ns, o.q, o.qd, o.effort)),
                (T.TF, self.tf.encode(t_ns, o.q.tolist())),  # what the recorder derives from /joint_states
                (T.EE_POSE, self.pose(t_ns, o.ee_position, o.ee_quaternion)),
                (T.EE_TWIST, self.six(t_ns, o.ee_twist)), (T.EE_WRENCH, self.six(t_ns, o.ee_wrench))]
        msgs += [(topic, data) for place, topic, data in extras if place == "after_plant"]
        for kind, (p, v, a) in sampled.items():
            if kind == "joint":
                msgs.append((T.JOINT_REFERENCE, self.ref(t_ns, p, v, a)))
            elif kind == "cartesian":
                msgs.append((T.CARTESIAN_REFERENCE, W.encode(CART_T, W.cartesian_reference(t_ns, p, v, a))))
            else:
                msgs.append((T.FORCE_REFERENCE, self.six(t_ns, p)))
        if contact_w is not None:
            msgs.append((T.CONTACT_WRENCH, self.six(t_ns, contact_w)))
        msgs.append((T.EFFORT_COMMAND, self.cmd(t_ns, tau)))
        msgs.append((T.CONTROLLER_STATE, self.state(t_ns, labels, values)))
        msgs += [(topic, data) for place, topic, data in extras if place == "last"]
        return msgs

    def _write_alone(self, row: tuple[Any, ...], labels: list[str], extras: list[tuple[str, str, bytes]]) -> None:
        msgs = self.step_messages(row, labels, extras)
        self.writer.write_step(row[0].t_ns, msgs)
        for topic, _ in msgs:
            self.counts[topic] = self.counts.get(topic, 0) + 1

    # --- blocks -----------------------------------------------------------------------------------
    def flush(self) -> None:
        """Encode and write the buffered steps."""
        rows, extras = self._rows, self._extras
        if not rows:
            return
        self._rows, self._extras = [], {}
        outs = [r[0] for r in rows]
        t = np.array([o.t_ns for o in outs], dtype=np.int64)
        q = np.array([o.q for o in outs])
        kinematics = [self.model.ee_transform_and_twist(o.true_q, o.true_qd) for o in outs]  # one pass for both
        poses = np.array([h for h, _ in kinematics])
        items: list[tuple[str, np.ndarray]] = [
            (T.CLOCK, W.clock_block(t)),
            (T.JOINT_STATES, self.js.block(t, q, np.array([o.qd for o in outs]), np.array([o.effort for o in outs]))),
            (T.TF, self.tf.block(t, q)),
            (T.EE_POSE, self.pose.block(t, poses[:, :3, 3], quaternions_from_matrices(poses[:, :3, :3]))),
            (T.EE_TWIST, self.six.block(t, np.array([v for _, v in kinematics]))),
            (T.EE_WRENCH, self.six.block(t, np.array([o.ee_wrench for o in outs]))),
        ]
        for kind in self._kinds:
            refs = [r[1][kind] for r in rows]
            if kind == "joint":
                p, v, a = (np.array([x[i] for x in refs]) for i in range(3))
                items.append((T.JOINT_REFERENCE, self.ref.block(t, p, v, a)))
            elif kind == "cartesian":
                items.append((T.CARTESIAN_REFERENCE, _rows_of(
                    [W.encode(CART_T, W.cartesian_reference(int(tk), *x)) for tk, x in zip(t, refs, strict=True)])))
            else:
                items.append((T.FORCE_REFERENCE, self.six.block(t, np.array([x[0] for x in refs]))))
        if self._contact:
            items.append((T.CONTACT_WRENCH, self.six.block(t, np.array([r[2] for r in rows]))))
        items.append((T.EFFORT_COMMAND, self.cmd.block(t, np.array([r[3] for r in rows]))))
        assert self._labels is not None
        values = np.array([r[4] for r in rows]).reshape(len(rows), len(self._labels))
        items.append((T.CONTROLLER_STATE, self.state.block(t, self._labels, values)))
        at = {"after_plant": 6, "last": len(items)}  # after /ee_wrench (see step_messages), or at the end
        self.writer.write_steps(t, items, {k: [(at[place], topic, data) for place, topic, data in more]
                                           for k, more in extras.items()})
        for topic, _ in items:
            self.counts[topic] = self.counts.get(topic, 0) + len(rows)
        for more in extras.values():
            for _, topic, _ in more:
                self.counts[topic] = self.counts.get(topic, 0) + 1

    def close(self) -> None:
        self.flush()


def _rows_of(messages: list[bytes]) -> np.ndarray:
    """Messages of one size as (B, size) uint8 (a block of a type without a block encoder)."""
    sizes = {len(m) for m in messages}
    if len(sizes) != 1:
        raise ValueError(f"messages of one block differ in size: {sorted(sizes)}")
    return np.frombuffer(b"".join(messages), dtype=np.uint8).reshape(len(messages), -1)


__all__ = ["DEFAULT_BLOCK_STEPS", "StepRecorder"]
