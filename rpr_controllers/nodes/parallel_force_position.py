"""Entry point parallel_force_position: an alias of `controller --ros-args -p scheme:=parallel_force_position`.

The law: rpr_controllers/parallel_force_position.py.
"""

from rpr_controllers.nodes.base import run_controller


def main() -> None:
    run_controller("parallel_force_position")


if __name__ == "__main__":
    main()
