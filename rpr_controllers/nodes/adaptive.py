"""Entry point adaptive: an alias of `controller --ros-args -p scheme:=adaptive`.

The law: rpr_controllers/adaptive.py.
"""

from rpr_controllers.nodes.base import run_controller


def main() -> None:
    run_controller("adaptive")


if __name__ == "__main__":
    main()
