"""Entry point of the op_inverse_dynamics controller node (see rpr_controllers/op_inverse_dynamics.py for the law)."""

from rpr_controllers.nodes.base import run_controller


def main() -> None:
    run_controller("op_inverse_dynamics")


if __name__ == "__main__":
    main()
