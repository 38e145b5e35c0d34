"""Shared command-line behaviour: one readable error line, the exit codes of
:mod:`rpr_interfaces.process`, and --debug for tracebacks."""

from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Callable, Sequence

from rpr_interfaces.process import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK
from rpr_sim.model.config import ConfigError

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_OK", "RunFailed", "error_line", "parser",
           "run_cli"]



class RunFailed(RuntimeError):
    """A run that started but could not finish; exit code 1."""


def error_line(prog: str, exc: BaseException) -> str:
    hint = getattr(exc, "hint", None)
    line = f"{prog}: error: {exc}"
    return f"{line}\n{prog}: hint: {hint}" if hint else line


def run_cli(prog: str, main: Callable[[Sequence[str] | None], int | None],
            argv: Sequence[str] | None = None) -> int:
    """Call ``main(argv)`` and turn exceptions into one line on stderr and an exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    try:
        return int(main(args) or 0)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (ConfigError, ValueError) as exc:
        if debug:
            traceback.print_exc()
        print(error_line(prog, exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except RunFailed as exc:
        if debug:
            traceback.print_exc()
        print(error_line(prog, exc), file=sys.stderr)
        return EXIT_FAILED
    except Exception as exc:
        if debug:
            traceback.print_exc()
        print(f"{prog}: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        if not debug:
            print(f"{prog}: hint: run again with --debug for the traceback", file=sys.stderr)
        return EXIT_FAILED


def parser(prog: str, description: str, epilog: str | None = None) -> argparse.ArgumentParser:
    """An ArgumentParser that exits with code 2 on bad arguments and knows --debug."""
    p = argparse.ArgumentParser(prog=prog, description=description, epilog=epilog,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    return p
