"""Entry point op_pd_gravity: an alias of `controller --ros-args -p scheme:=op_pd_gravity`.

The law: rpr_controllers/op_pd_gravity.py.
"""

from rpr_controllers.nodes.base import run_controller


def main() -> None:
    run_controller("op_pd_gravity")


if __name__ == "__main__":
    main()
