"""The whole scenario in one process, no middleware: plant, environment, trajectory and controller.

This is the embedded reference the node graph must reproduce. It runs the same core objects in the
same order as the lockstep protocol (DESIGN.md), so the joint states agree bit for bit:

    for k = 0 .. N:
        plant publishes state k (/clock, /joint_states, /ee_pose, /ee_twist, /ee_wrench)
        trajectory answers /clock t_k with the references sampled at t_k
        environment answers /ee_pose, /ee_twist of step k with /contact_wrench stamped t_k
        controller answers state k + references k (+ /ee_wrench k) with /effort_command stamped t_k
        plant applies command k and contact k over one period (k < N)

With a bag directory it writes the same topics and message contents as the recorder would, and what
the recorder adds itself: /tf per joint state and /tf_static once (rpr_sim.nodes.tf), /robot_description
(the plant's URDF), /environment/markers once and /controller/markers every MARKERS_EVERY steps
(rpr_interfaces.markers, the bytes the nodes publish). rpr_sim.tools.step_recorder encodes the bag a block of
steps at a time with numpy; the file is the one step-by-step encoding writes, byte for byte.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rpr_controllers.base import Controller, References, State
from rpr_controllers.nodes import markers as CM
from rpr_interfaces import markers as MK
from rpr_interfaces import topics as T
from rpr_interfaces import wire as W
from rpr_interfaces.bag import BagWriter
from rpr_sim.model import load_robot
from rpr_sim.tools.plan import Plan, plan_of
from rpr_sim.tools.scenario import Scenario
from rpr_sim.tools.step_recorder import DEFAULT_BLOCK_STEPS, StepRecorder
from rpr_sim.world.contact import contact_from_config
from rpr_sim.world.plant import Plant
from rpr_sim.world.trajectories import reference_from_config

DIAGNOSTICS_EVERY = 100  # steps; the plant node's default
DIAG_T = T.TOPICS[T.PLANT_DIAGNOSTICS].type


@dataclass
class World:
    """The core objects of one scenario, built from its plan."""

    plan: Plan
    plant: Plant
    contact: Any  # a ContactModel (NoContact: free space run as a node), or None for free space
    references: dict[str, Any]
    controller: Controller

    @property
    def scenario(self) -> Scenario:
        return self.plan.scenario

    @property
    def model(self):
        return self.plant.model


def build_world(source: Scenario | Plan) -> World:
    """The plant, the contact model, the references and the controller of a plan (a scenario's, in lockstep)."""
    plan = source if isinstance(source, Plan) else plan_of(source, mode="lockstep")
    sc = plan.scenario
    model = load_robot(plan.robot)
    plant = Plant(model, sc.q0, sc.qd0, dt=sc.dt, substeps=sc.substeps, method=sc.integrator,
                  effort_limit=np.array(sc.plant["effort_limit"]), max_contact_force=sc.plant["max_contact_force"],
                  safe_damping=np.array(sc.plant["safe_damping"]), sensors=sc.sensors)
    # free space is no model, unless the environment runs as a node: then NoContact, as that node has
    contact = contact_from_config(sc.contact_section()) if plan.environment_node else None
    dims = {"joint": model.nq, "cartesian": 3, "force": 3}
    refs = {kind: reference_from_config(sc.section("reference").section(kind), kind, dims[kind])
            for kind in plan.references}
    law = plan.law(load_robot(plan.controller_robot), dict(plan.law_params))
    return World(plan=plan, plant=plant, contact=contact, references=refs, controller=Controller(law))


@dataclass
class RunResult:
    steps: int
    wall_time: float
    bag_dir: str | None
    published: dict[str, int] = field(default_factory=dict)
    final_q: np.ndarray | None = None
    loop_started: float = 0.0  # time.monotonic() at the first step
    loop_time: float = 0.0  # the steps alone; wall_time adds the bag's close

    @property
    def real_time_factor(self) -> float:
        return 0.0 if self.wall_time <= 0 else self.sim_time / self.wall_time

    sim_time: float = 0.0


def run(source: Scenario | Plan, bag_dir: str | Path | None = None, *, progress=None, record: bool = True,
        block_steps: int = DEFAULT_BLOCK_STEPS) -> RunResult:
    """Run a plan (or a scenario's) to its end. ``progress(k, N)`` is called every 1000 steps if given. The bag is
    encoded ``block_steps`` steps at a time (rpr_sim.tools.step_recorder; 1 = step by step, the same bytes)."""
    if block_steps < 1:
        raise ValueError(f"block_steps must be >= 1, got {block_steps}")
    world = build_world(source)
    sc = world.scenario
    plant, contact, refs, controller = world.plant, world.contact, world.references, world.controller
    model = plant.model
    needs_wrench = "wrench" in controller.law.NEEDS
    free_wrench = None  # free space run as a node: its zero wrench, without reading the end effector
    if contact is not None and contact.free_space:
        free_wrench = np.zeros(6)
        free_wrench.flags.writeable = False
    N = sc.steps
    writer = recorder = None
    topics = world.plan.topics  # what the recorder would record
    markers = T.CONTROLLER_MARKERS in topics
    counts: dict[str, int] = dict.fromkeys(topics, 0)
    if bag_dir is not None and record:
        from rpr_sim.model.urdf import urdf_from_model
        from rpr_sim.nodes.tf import TfTree

        writer = BagWriter(bag_dir)
        for name, type_name in {**topics, T.TF: T.TOPICS[T.TF].type, T.TF_STATIC: T.TOPICS[T.TF_STATIC].type}.items():
            writer.add_topic(name, type_name, T.offered_qos_yaml(T.LATCHED_QOS if name in T.LATCHED_TOPICS
                                                                 else T.DATA_QOS))
        tf = TfTree(model)
        writer.write(T.TF_STATIC, tf.encode_static(0), 0)
        urdf = W.encode(T.TOPICS[T.ROBOT_DESCRIPTION].type, {"data": urdf_from_model(model)})
        writer.write(T.ROBOT_DESCRIPTION, urdf + b"\0" * (-len(urdf) & 3), 0)  # padded as on the wire
        counts.update({T.TF: 0, T.TF_STATIC: 1, T.ROBOT_DESCRIPTION: 1})
        if contact is not None:
            writer.write(T.ENVIRONMENT_MARKERS, MK.encode(MK.environment_markers(contact.describe())), 0)
            counts[T.ENVIRONMENT_MARKERS] = 1
        marker_model = load_robot(sc.controller_robot)  # fk for the markers, apart from the law's model
        recorder = StepRecorder(writer, model, tf, block_steps=block_steps)
    loop_started = time.monotonic()
    start = time.perf_counter()
    loop_time = None
    try:
        for k in range(N + 1):
            o = plant.outputs()
            t_ns = o.t_ns
            t = T.seconds(t_ns)
            sampled = {kind: ref.sample(t) for kind, ref in refs.items()}
            contact_w = None if contact is None else free_wrench if free_wrench is not None else \
                contact.wrench_on_ee(o.ee_position, o.ee_twist[:3])
            reference = References(joint=sampled.get("joint"), cartesian=sampled.get("cartesian"),
                                   force=sampled["force"][0] if "force" in sampled else None)
            tau = controller.step(t, State(o.q, o.qd), reference, o.ee_wrench if needs_wrench else None)
            if recorder is not None:
                labels, values = controller.law.diagnostics()
                extras = None
                if k % DIAGNOSTICS_EVERY == 0:
                    extras = [("after_plant", T.PLANT_DIAGNOSTICS, W.encode(DIAG_T, W.diagnostics(
                        t_ns, model.name, plant.counters.values(), "running")))]
                if markers and (controller.steps - 1) % MK.MARKERS_EVERY == 0:  # as the controller node does
                    extras = [*(extras or []), ("last", T.CONTROLLER_MARKERS, MK.encode(CM.controller_markers_for(
                        t_ns, law=controller.law, model=marker_model, q=o.q, reference=reference,
                        wrench=o.ee_wrench if needs_wrench else None, labels=labels, values=values)))]
                recorder.record(o, sampled, contact_w, tau, labels, values, extras)
            if k < N:
                plant.apply(tau, plant.check_contact(contact_w) if contact_w is not None else None)
            if progress is not None and k % 1000 == 0:
                progress(k, N)
        loop_time = time.perf_counter() - start
    finally:
        if recorder is not None:
            try:
                recorder.close()
            finally:
                writer.close()
                counts.update(recorder.counts)
    wall = time.perf_counter() - start
    return RunResult(steps=N, wall_time=wall, bag_dir=str(bag_dir) if writer else None, published=counts,
                     final_q=plant.q.copy(), sim_time=N * plant.period_ns / 1e9, loop_started=loop_started,
                     loop_time=wall if loop_time is None else loop_time)

