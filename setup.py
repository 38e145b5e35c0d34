"""ament_python package rpr_arm: a simulator and control stack for a 3-DOF RPR arm."""

from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "rpr_arm"
HERE = Path(__file__).resolve().parent


def config_data_files() -> list[tuple[str, list[str]]]:
    """Install every file under config/ to share/rpr_arm/config, keeping the tree."""
    entries: dict[str, list[str]] = {}
    for path in sorted((HERE / "config").rglob("*")):
        if path.is_file():
            rel = path.relative_to(HERE)
            entries.setdefault(f"share/{PACKAGE}/{rel.parent.as_posix()}", []).append(rel.as_posix())
    return sorted(entries.items())


NODES = {
    # world
    "plant": "rpr_sim.nodes.plant:main",
    "environment": "rpr_sim.nodes.environment:main",
    "trajectory": "rpr_sim.nodes.trajectory:main",
    "recorder": "rpr_sim.nodes.recorder:main",
}
SCHEMES = ["joint_pd_gravity", "joint_inverse_dynamics", "adaptive", "op_pd_gravity", "op_inverse_dynamics",
           "compliance", "force_control", "parallel_force_position", "admittance"]
NODES["controller"] = "rpr_controllers.nodes.base:main"  # any law: controller --ros-args -p scheme:=<name>
NODES.update({s: f"rpr_controllers.nodes.{s}:main" for s in SCHEMES})  # the aliases: controller with scheme s
#: the law plugin group (rpr_controllers/plugins.py): a user's package registers its laws the same way
LAWS = [f"{s} = rpr_controllers.{s}:LAW" for s in SCHEMES]

TOOLS = {
    "rpr-model": "rpr_sim.tools.model_cli:main",
    "rpr-run": "rpr_sim.tools.runner:main",
    "rpr-report": "rpr_sim.tools.report:main",
    "rpr-bag-recover": "rpr_sim.tools.bag_recover:main",
    "rpr-urdf": "rpr_sim.tools.urdf_cli:main",
    "rpr-replay": "rpr_sim.tools.replay:main",
    "rpr-play": "rpr_sim.tools.play:main",
    "rpr-sweep": "rpr_sim.tools.sweep:main",
    "rpr-identify": "rpr_sim.tools.identify:main",
}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["rpr_sim*", "rpr_controllers*", "rpr_interfaces*", "rpr_arm*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        *config_data_files(),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="rpr_arm maintainers",
    maintainer_email="rpr-arm@example.org",
    description="ROS 2 Jazzy simulator and model-based control stack for a 3-DOF RPR arm.",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={
        "console_scripts": [f"{name} = {target}" for name, target in {**NODES, **TOOLS}.items()],
        "rpr_arm.laws": LAWS,
        "pytest11": ["rpr_arm = rpr_arm.testing"],  # the test kit for users' laws (docs/own_controller.md)
    },
)
