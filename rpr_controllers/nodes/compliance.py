"""Entry point compliance: an alias of `controller --ros-args -p scheme:=compliance`.

The law: rpr_controllers/compliance.py.
"""

from rpr_controllers.nodes.base import run_controller


def main() -> None:
    run_controller("compliance")


if __name__ == "__main__":
    main()
