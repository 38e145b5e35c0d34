"""Entry point of the joint_pd_gravity controller node (see rpr_controllers/joint_pd_gravity.py for the law)."""

from rpr_controllers.nodes.base import run_controller


def main() -> None:
    run_controller("joint_pd_gravity")


if __name__ == "__main__":
    main()
