"""Entry point of the compliance controller node (see rpr_controllers/compliance.py for the law)."""

from rpr_controllers.nodes.base import run_controller


def main() -> None:
    run_controller("compliance")


if __name__ == "__main__":
    main()
