"""Entry point of the adaptive controller node (see rpr_controllers/adaptive.py for the law)."""

from rpr_controllers.nodes.base import run_controller


def main() -> None:
    run_controller("adaptive")


if __name__ == "__main__":
    main()
