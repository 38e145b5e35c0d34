"""rpr-model: print a robot's kinematics and dynamics at a configuration."""

from __future__ import annotations

import sys
from collections.abc import Sequence

import numpy as np

from rpr_sim.model import load_robot
from rpr_sim.tools.cli import parser, run_cli

EPILOG = """examples:
  rpr-model rpr --q 0.7854 -0.1 0        # the report's section 2.3 pose: static torques
  rpr-model rpr --ik 0.3 -0.05 0.6       # every IK branch, and the one within the limits
  rpr-model config/robots/pendulum.yaml
"""


def _main(argv: Sequence[str] | None) -> int:
    p = parser("rpr-model", "Print the end-effector pose, B(q), g(q) and static torques of a robot.", EPILOG)
    p.add_argument("robot", nargs="?", default="rpr", help="robot name in config/robots or a YAML path")
    p.add_argument("--q", nargs="+", type=float, help="joint configuration (default: zeros)")
    p.add_argument("--ik", nargs=3, type=float, metavar=("X", "Y", "Z"), help="solve the IK for a point")
    a = p.parse_args(argv)
    m = load_robot(a.robot)
    q = np.zeros(m.nq) if a.q is None else np.array(a.q)
    if q.shape != (m.nq,):
        raise ValueError(f"--q needs {m.nq} values for robot '{m.name}', got {q.size}")
    np.set_printoptions(precision=6, suppress=True)
    print(f"robot {m.name}: {m.nq} joints {m.joint_names} ({', '.join(m.joint_types)})")
    print(f"q                 = {q}")
    print(f"ee position       = {m.ee_position(q)}")
    print(f"ee ZYZ angles     = {m.ee_pose(q)[3:]}")
    print(f"static torque g(q)= {m.gravity(q)}")
    print(f"manipulability    = {m.manipulability(q):.6g}")
    print("B(q) =")
    print(m.mass_matrix(q))
    if a.ik is not None:
        target = np.array(a.ik)
        for i, sol in enumerate(m.ik_all(target)):
            print(f"ik branch {i}: {sol}")
        print(f"ik (within limits, closest to q) = {m.ik(target, q_hint=q)}")
    return 0


def main(argv: Sequence[str] | None = None) -> None:
    sys.exit(run_cli("rpr-model", _main, argv))


if __name__ == "__main__":
    main()
