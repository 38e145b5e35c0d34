"""Entry point of the parallel_force_position controller node (the law: rpr_controllers/parallel_force_position.py)."""

from rpr_controllers.nodes.base import run_controller


def main() -> None:
    run_controller("parallel_force_position")


if __name__ == "__main__":
    main()
