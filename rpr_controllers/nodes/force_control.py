"""Entry point force_control: an alias of `controller --ros-args -p scheme:=force_control`.

The law: rpr_controllers/force_control.py.
"""

from rpr_controllers.nodes.base import run_controller


def main() -> None:
    run_controller("force_control")


if __name__ == "__main__":
    main()
