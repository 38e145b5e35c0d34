"""Entry point joint_inverse_dynamics: an alias of `controller --ros-args -p scheme:=joint_inverse_dynamics`.

The law: rpr_controllers/joint_inverse_dynamics.py.
"""

from rpr_controllers.nodes.base import run_controller


def main() -> None:
    run_controller("joint_inverse_dynamics")


if __name__ == "__main__":
    main()
