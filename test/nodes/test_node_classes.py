"""Every node is a class at module level, as ros2/examples write them: importable, subclassable and
built in-process like any rclpy node (its parameters declared with descriptors), with main() last."""

from __future__ import annotations

import importlib
import inspect

import numpy as np
import pytest
import rclpy
from rclpy.node import Node

from rpr_sim.nodes.common import RprNode

NODES = {
    "rpr_sim.nodes.plant": "PlantNode",
    "rpr_sim.nodes.environment": "EnvironmentNode",
    "rpr_sim.nodes.trajectory": "TrajectoryNode",
    "rpr_sim.nodes.recorder": "RecorderNode",
    "rpr_controllers.nodes.base": "ControllerNode",
}


@pytest.mark.parametrize("module", sorted(NODES))
def test_the_node_class_is_at_module_level_and_main_is_last(module):
    mod = importlib.import_module(module)
    cls = getattr(mod, NODES[module])
    assert inspect.isclass(cls) and issubclass(cls, RprNode) and issubclass(cls, Node)
    assert cls.__qualname__ == NODES[module]  # not built inside a function
    if module != "rpr_controllers.nodes.base":
        source = inspect.getsource(mod)
        assert source.rstrip().endswith('if __name__ == "__main__":\n    main()')
        assert callable(mod.main)


@pytest.fixture
def context(domain_id):
    ctx_args = ["--ros-args", "-p", "plant:duration:=0.01", "-p", "robot:=rpr"]  # node-scoped, and global
    rclpy.init(args=ctx_args, domain_id=domain_id)
    yield
    rclpy.shutdown()


@pytest.mark.ros
def test_a_node_is_built_in_process_and_can_be_subclassed(context):
    from rpr_controllers.nodes.base import ControllerNode
    from rpr_sim.nodes.plant import PlantNode

    class LoudPlant(PlantNode):
        def counters(self, window: bool = True) -> dict[str, float]:
            return {**super().counters(window), "loud": 1.0}

    plant = LoudPlant()
    try:
        assert plant.get_name() == "plant"
        assert plant.get_parameter("duration").value == 0.01
        described = plant.describe_parameter("dt")
        assert described.floating_point_range and described.description
        assert plant.counters()["loud"] == 1.0 and plant.plant.k == 0
    finally:
        plant.destroy_node()
    controller = ControllerNode("joint_pd_gravity")
    try:
        assert controller.get_name() == "joint_pd_gravity"
        assert [p.name for p in controller.PARAMS][:3] == ["scheme", "robot", "mode"]  # the law's, then its own
        assert controller.get_parameter("scheme").value == "joint_pd_gravity"
        assert controller.describe_parameter("scheme").read_only
        assert controller.has_parameter("KP") and controller.law_cls.__name__ == type(controller.law).__name__
    finally:
        controller.destroy_node()


@pytest.mark.ros
def test_refused_inputs_stamped_far_ahead_do_not_grow_the_controllers_memory(context):
    """A hostile publisher stamping bad references ever further ahead: the steps waiting for a hold are
    bounded (MAX_PENDING_HOLDS, the farthest dropped), and those already answered are let go."""
    from rpr_controllers.nodes.base import MAX_PENDING_HOLDS, ControllerNode

    controller = ControllerNode("joint_pd_gravity")
    try:
        controller.latest["joint"] = (np.zeros(3), np.zeros(3), np.zeros(3))  # a valid reference came before
        for k in range(10 * MAX_PENDING_HOLDS):
            controller.hold_last("joint", controller.joint, 1_000_000 * (k + 1))
        pending = controller.pending_holds["joint"]
        assert len(pending) == MAX_PENDING_HOLDS
        assert max(pending) == 1_000_000 * MAX_PENDING_HOLDS  # the nearest stamps are kept
        controller.last_answered = 1_000_000 * 10
        controller.release_holds()
        assert min(pending) == 1_000_000 * 11
    finally:
        controller.destroy_node()


@pytest.mark.ros
def test_inputs_refused_before_ready_are_counted_but_not_published(context):
    """Before every subscriber is matched (the recorder among them) a refused input is counted, and
    published on /controller/diagnostics only once the node is ready: a message published earlier could
    miss the recorder, and the bag would lose what the node says it published."""
    from rpr_controllers.nodes.base import ControllerNode
    from rpr_interfaces import topics as T

    controller = ControllerNode("joint_pd_gravity")
    try:
        assert not controller.live
        controller.on_state(b"\x00\x01\x00\x00garbage")
        assert controller.refused == 1 and controller.refused_by == {"joint state": 1}
        assert controller.published.get(T.CONTROLLER_DIAGNOSTICS, 0) == 0
    finally:
        controller.destroy_node()


@pytest.mark.ros
def test_a_half_built_node_is_destroyed_when_its_init_raises(context):
    """A bad parameter raises inside the node's __init__, after the rclpy Node exists: build_node destroys
    that node before the error goes on, so run_node does not shut rclpy down under a live participant."""
    from rpr_sim.model.config import ConfigError
    from rpr_sim.nodes.common import build_node
    from rpr_sim.nodes.plant import PlantNode

    destroyed: list[str] = []

    class BadPlant(PlantNode):
        def __init__(self):
            super().__init__()
            raise ConfigError("parameter 'robot': refused by the test", file="node plant")

        def destroy_node(self):
            destroyed.append(self.get_name())
            return super().destroy_node()

    with pytest.raises(ConfigError, match="refused by the test"):
        build_node(BadPlant)
    assert destroyed == ["plant"]

    class GoodPlant(BadPlant):
        def __init__(self):
            PlantNode.__init__(self)

    plant = build_node(GoodPlant)  # built whole: the caller owns it, nothing is destroyed
    assert destroyed == ["plant"] and plant.get_name() == "plant"
    plant.destroy_node()
    assert destroyed == ["plant", "plant"]


CHILD = """
import sys
from rpr_sim.nodes import plant

destroy = plant.PlantNode.destroy_node
def loud_destroy(self):
    print("destroyed", self.get_name(), flush=True)
    return destroy(self)
plant.PlantNode.destroy_node = loud_destroy
plant.main(["plant", "--ros-args", "-p", "dt:=-1.0"])
"""


@pytest.mark.ros
def test_the_entry_point_destroys_its_half_built_node(domain_id, tmp_path):
    """The same through run_node, as `ros2 run rpr_arm plant` with an out-of-range dt: the error is
    printed, the half-built node destroyed, and the process exits with the bad-input code."""
    import os
    import subprocess
    import sys

    from rpr_interfaces.process import EXIT_BAD_INPUT

    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id)}
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, cwd=tmp_path, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == EXIT_BAD_INPUT, out.stderr
    assert "parameter 'dt'" in out.stderr and "out of range" in out.stderr
    assert out.stdout.splitlines() == ["destroyed plant"]
