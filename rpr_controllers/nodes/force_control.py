"""Entry point of the force_control controller node (see rpr_controllers/force_control.py for the law)."""

from rpr_controllers.nodes.base import run_controller


def main() -> None:
    run_controller("force_control")


if __name__ == "__main__":
    main()
