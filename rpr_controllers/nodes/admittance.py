"""Entry point admittance: an alias of `controller --ros-args -p scheme:=admittance`.

The law: rpr_controllers/admittance.py.
"""

from rpr_controllers.nodes.base import run_controller


def main() -> None:
    run_controller("admittance")


if __name__ == "__main__":
    main()
