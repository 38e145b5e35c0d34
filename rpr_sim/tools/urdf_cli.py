"""rpr-urdf: write the URDF of a robot YAML.

    rpr-urdf config/robots/rpr.yaml -o rpr.urdf      # or a robot name: rpr-urdf pendulum
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from rpr_sim.model.urdf import urdf_from_robot, urdf_summary
from rpr_sim.tools.cli import EXIT_OK, parser, run_cli

__all__ = ["main"]


EPILOG = """examples:
  rpr-urdf config/robots/rpr.yaml -o rpr.urdf    # the 3-DOF arm
  rpr-urdf pendulum                              # to stdout
  rpr-urdf rpr -o rpr.urdf && check_urdf rpr.urdf  # urdfdom's checker, on a full ROS install

exit codes: 0 ok, 2 bad input (no such robot, an invalid YAML, an unwritable output)
"""


def _main(argv: Sequence[str] | None) -> int:
    p = parser("rpr-urdf", "Write the URDF of a robot YAML (links, joints with limits, inertials, visuals).",
               EPILOG)
    p.add_argument("robot", help="robot name in config/robots, or a path to a robot YAML")
    p.add_argument("-o", "--output", type=Path, help="write the URDF here (default: stdout)")
    a = p.parse_args(argv)
    text = urdf_from_robot(a.robot)
    if a.output is None:
        sys.stdout.write(text)
        return EXIT_OK
    try:
        a.output.write_text(text)
    except OSError as exc:
        raise ValueError(f"cannot write {a.output}: {exc.strerror or exc}") from None
    print(f"wrote {a.output} ({urdf_summary(text)})", file=sys.stderr)
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> None:
    sys.exit(run_cli("rpr-urdf", _main, argv))


if __name__ == "__main__":
    main()

