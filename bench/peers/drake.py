"""Drake: a discrete MultibodyPlant (time step = the control period) under Drake's own
InverseDynamicsController, the reference from Drake's Sine system, everything in one Diagram.

The plant is parsed from the arm's URDF when ``rpr_sim.model.urdf`` provides one (see ``URDF_FUNCTIONS``),
otherwise built programmatically from RobotModel's Pinocchio model: each joint's placement in its
parent body, its axis, and each body's mass, COM and central inertia. Either way it is validated
against RobotModel first (B, g, RNEA). The controller gets its own continuous copy of the plant
(Drake's usual set-up). No Python runs inside the loop: ``Simulator.AdvanceTo`` drives the C++ diagram.
"""

from __future__ import annotations

import time

import numpy as np

from bench.peers import BenchSpec, PeerRun

URDF_FUNCTIONS = ("urdf_text", "to_urdf", "urdf_from_model", "model_to_urdf", "make_urdf", "build_urdf",
                  "urdf_string")
_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def available() -> tuple[bool, str]:
    try:
        from pydrake.multibody.plant import MultibodyPlant  # noqa: F401
    except Exception as exc:  # ImportError, or a binary wheel that does not load here
        return False, f"pydrake cannot be imported here ({type(exc).__name__}: {str(exc).splitlines()[0]})"
    try:
        from importlib.metadata import version

        return True, f"drake {version('drake')}"
    except Exception:
        return True, "drake (version unknown)"


def urdf_text(model) -> tuple[str | None, str]:
    """The arm's URDF from rpr_sim.model.urdf (another module, maybe not there yet), or (None, why not)."""
    try:
        from rpr_sim.model import urdf
    except ImportError:
        return None, "rpr_sim/model/urdf.py does not exist"
    for name in URDF_FUNCTIONS:
        fn = getattr(urdf, name, None)
        if not callable(fn):
            continue
        for arg in (model, model.description.file):
            try:
                text = fn(arg)
            except Exception:
                continue
            if isinstance(text, str) and "<robot" in text:
                return text, f"rpr_sim.model.urdf.{name}"
    return None, f"rpr_sim/model/urdf.py has none of {', '.join(URDF_FUNCTIONS)} returning URDF text"


def _plant_from_urdf(model, text: str, time_step: float):
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(time_step)
    Parser(plant).AddModelsFromString(text, "urdf")
    root = plant.GetJointByName(model.joint_names[0]).parent_body()
    if root.index() != plant.world_body().index():
        plant.WeldFrames(plant.world_frame(), root.body_frame())
    actuated = {plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices()}
    for name in model.joint_names:
        if name not in actuated:
            plant.AddJointActuator(f"{name}_motor", plant.GetJointByName(name))
    return plant


def _plant_from_model(model, time_step: float):
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import (
        FixedOffsetFrame,
        PrismaticJoint,
        RevoluteJoint,
        RotationalInertia,
        SpatialInertia,
    )

    pm = model.pin_model
    plant = MultibodyPlant(time_step)
    bodies = [plant.world_body()]
    for i in range(1, pm.njoints):
        inertia = pm.inertias[i]
        I = np.asarray(inertia.inertia)
        M = SpatialInertia.MakeFromCentralInertia(
            inertia.mass, np.asarray(inertia.lever),
            RotationalInertia(I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]))
        body = plant.AddRigidBody(f"body{i}", M)
        X_PJ = RigidTransform(np.asarray(pm.jointPlacements[i].homogeneous))
        frame = plant.AddFrame(FixedOffsetFrame(f"joint{i}_frame", bodies[pm.parents[i]].body_frame(), X_PJ))
        short = pm.joints[i].shortname()  # JointModelRZ, JointModelPZ, ...
        kind, axis = short[-2], np.array(_AXES.get(short[-1], (0.0, 0.0, 0.0)))
        name = pm.names[i]
        if kind == "R" and axis.any():
            joint = plant.AddJoint(RevoluteJoint(name, frame, body.body_frame(), axis))
        elif kind == "P" and axis.any():
            joint = plant.AddJoint(PrismaticJoint(name, frame, body.body_frame(), axis))
        else:
            raise ValueError(f"joint {name}: {short} is not a revolute or prismatic joint about x, y or z")
        plant.AddJointActuator(f"{name}_motor", joint)
        bodies.append(body)
    return plant


def build_plant(model, time_step: float, *, prefer_urdf: bool = True):
    """(finalized MultibodyPlant, how it was built, Drake's position index of each of our joints)."""
    plant, how = None, ""
    if prefer_urdf:
        text, source = urdf_text(model)
        if text is not None:
            try:
                plant, how = _plant_from_urdf(model, text, time_step), f"parsed from the URDF of {source}"
            except Exception as exc:  # a URDF Drake refuses: fall back, and say so
                how = f"Drake refused the URDF of {source} ({type(exc).__name__}); "
        else:
            how = f"{source}; "
    if plant is None:
        plant = _plant_from_model(model, time_step)
        how += "built programmatically from RobotModel's Pinocchio model (joint placements, axes, inertias)"
    plant.mutable_gravity_field().set_gravity_vector(np.asarray(model.gravity_vector, dtype=float))
    plant.Finalize()
    order = np.array([plant.GetJointByName(n).position_start() for n in model.joint_names])
    if sorted(order.tolist()) != list(range(model.nq)) or plant.num_positions() != model.nq:
        raise ValueError(f"Drake's plant has {plant.num_positions()} positions, joint order {order.tolist()}")
    return plant, how, order


def _permutation(order: np.ndarray) -> np.ndarray:
    """P with x_drake = P x_ours."""
    n = order.size
    P = np.zeros((n, n))
    P[order, np.arange(n)] = 1.0
    return P


class Peer:
    name = "drake"

    def __init__(self, model, prefer_urdf: bool = True):
        from pydrake.multibody.tree import MultibodyForces

        self.model = model
        self.prefer_urdf = prefer_urdf
        self.plant, self.how, order = build_plant(model, 0.0, prefer_urdf=prefer_urdf)
        self.P = _permutation(order)
        self.context = self.plant.CreateDefaultContext()
        self.forces = MultibodyForces(self.plant)

    def _set(self, q, qd=None) -> None:
        self.plant.SetPositions(self.context, self.P @ q)
        self.plant.SetVelocities(self.context, self.P @ (np.zeros_like(q) if qd is None else qd))

    # --- validation -----------------------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        self._set(q)
        return self.P.T @ self.plant.CalcMassMatrix(self.context) @ self.P

    def gravity(self, q: np.ndarray) -> np.ndarray:
        self._set(q)
        return -(self.P.T @ self.plant.CalcGravityGeneralizedForces(self.context))  # Drake's tau_g = -g(q)

    def rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        self._set(q, qd)
        self.plant.CalcForceElementsContribution(self.context, self.forces)  # gravity is a force element
        return self.P.T @ self.plant.CalcInverseDynamics(self.context, self.P @ qdd, self.forces)

    # --- the benchmark --------------------------------------------------------------------------
    def _simulator(self, spec: BenchSpec, log: bool):
        from pydrake.systems.analysis import Simulator
        from pydrake.systems.controllers import InverseDynamicsController
        from pydrake.systems.framework import DiagramBuilder
        from pydrake.systems.primitives import Adder, ConstantVectorSource, LogVectorOutput, Multiplexer, Sine

        n = self.model.nq
        builder = DiagramBuilder()
        plant, _, order = build_plant(self.model, spec.dt, prefer_urdf=self.prefer_urdf)
        builder.AddSystem(plant)
        ctrl_plant, _, _ = build_plant(self.model, 0.0, prefer_urdf=self.prefer_urdf)
        P = _permutation(order)
        idc = builder.AddSystem(InverseDynamicsController(ctrl_plant, P @ spec.KP, np.zeros(n), P @ spec.KD, True))
        sine = builder.AddSystem(Sine(P @ spec.amplitude, P @ spec.omega, np.zeros(n), True))
        offset = builder.AddSystem(ConstantVectorSource(P @ spec.offset))
        q_d = builder.AddSystem(Adder(2, n))
        x_d = builder.AddSystem(Multiplexer([n, n]))
        builder.Connect(offset.get_output_port(0), q_d.get_input_port(0))
        builder.Connect(sine.get_output_port(0), q_d.get_input_port(1))
        builder.Connect(q_d.get_output_port(0), x_d.get_input_port(0))
        builder.Connect(sine.get_output_port(1), x_d.get_input_port(1))
        builder.Connect(x_d.get_output_port(0), idc.get_input_port_desired_state())
        builder.Connect(sine.get_output_port(2), idc.get_input_port_desired_acceleration())
        builder.Connect(plant.get_state_output_port(), idc.get_input_port_estimated_state())
        builder.Connect(idc.get_output_port_control(), plant.get_actuation_input_port())
        logger = LogVectorOutput(plant.get_state_output_port(), builder, spec.dt) if log else None
        diagram = builder.Build()
        sim = Simulator(diagram)
        pctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
        plant.SetPositions(pctx, P @ spec.q0)
        plant.SetVelocities(pctx, P @ spec.qd0)
        sim.Initialize()
        return sim, plant, logger, P

    def run(self, spec: BenchSpec, log: bool = True) -> PeerRun:
        """With ``log`` a VectorLogSink samples the state every period (for the tracking error)."""
        t0 = time.perf_counter()
        sim, plant, logger, P = self._simulator(spec, log)
        setup = time.perf_counter() - t0
        start = time.perf_counter()
        sim.AdvanceTo(spec.steps * spec.dt)
        wall = time.perf_counter() - start
        n = self.model.nq
        q = np.full((spec.steps + 1, n), np.nan)
        if logger is not None:
            x = logger.FindLog(sim.get_context()).data().T  # (samples, 2n), every dt from t = 0
            m = min(len(x), spec.steps + 1)
            q[:m] = x[:m, :n] @ P  # back to our joint order
        q[-1] = plant.GetPositions(plant.GetMyContextFromRoot(sim.get_context())) @ P
        notes = ("discrete MultibodyPlant + InverseDynamicsController + Sine in one Diagram, Simulator.AdvanceTo"
                 + ("; VectorLogSink on the state every step" if log else "; no logging"))
        return PeerRun("drake", spec.steps, wall, q, setup_time=setup, notes=notes,
                       extra={"plant": self.how, "logged": log})
