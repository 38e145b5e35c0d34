"""Entry point of the admittance controller node (see rpr_controllers/admittance.py for the law)."""

from rpr_controllers.nodes.base import run_controller


def main() -> None:
    run_controller("admittance")


if __name__ == "__main__":
    main()
