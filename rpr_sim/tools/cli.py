"""Shared command-line behaviour: one readable error line, the exit codes of
:mod:`rpr_interfaces.process`, and --debug for tracebacks."""

from __future__ import annotations

import argparse
import signal
import sys
import traceback
from collections.abc import Callable, Sequence
from typing import Any

from rpr_interfaces.process import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    STOP_SIGNALS,
    exit_code_of,
    signal_name,
)
from rpr_sim.model.config import ConfigError

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "Interrupted",
    "RunFailed",
    "error_line",
    "hold_stop_signals",
    "parser",
    "run_cli",
    "stop_signal_received",
]


class RunFailed(RuntimeError):
    """A run that started but could not finish; exit code 1."""


class Interrupted(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP: unwinds like Ctrl-C (every ``finally`` runs), exit code 128 + signum."""

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signal_name(signum))
        self.signum = signum


#: the stop signals received by this process, newest last (``stop_signal_received``)
_RECEIVED: list[int] = []


def _interrupt(signum: int, _frame: Any) -> None:
    _RECEIVED.append(signum)
    raise Interrupted(signum)


def stop_signal_received() -> int | None:
    """The newest stop signal ``_interrupt`` raised for, or None. Raised inside a call into rclpy's C++
    (pybind11), the Interrupted can come out as another exception ("Unable to convert call argument"):
    a caller that sees one after a stop signal treats it as that stop."""
    return _RECEIVED[-1] if _RECEIVED else None


class hold_stop_signals:  # noqa: N801 (a context manager, used like a function)
    """Within the block, a stop signal is noted (``self.signum``) instead of raised: for the clean
    stop itself, which a second Ctrl-C or a SIGTERM after the first must not cut short."""

    def __enter__(self) -> hold_stop_signals:
        self.signum: int | None = None
        self._old = {s: signal.signal(s, self._note) for s in STOP_SIGNALS}
        return self

    def _note(self, signum: int, _frame: Any) -> None:
        self.signum = self.signum or signum

    def __exit__(self, *_exc: Any) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


def error_line(prog: str, exc: BaseException) -> str:
    hint = getattr(exc, "hint", None)
    line = f"{prog}: error: {exc}"
    return f"{line}\n{prog}: hint: {hint}" if hint else line


def run_cli(prog: str, main: Callable[[Sequence[str] | None], int | None],
            argv: Sequence[str] | None = None) -> int:
    """Call ``main(argv)`` and turn exceptions into one line on stderr and an exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    # SIGINT too: a background job of a script starts with it ignored, and kill -INT must still stop it
    old = {s: signal.signal(s, _interrupt) for s in STOP_SIGNALS}
    _RECEIVED.clear()
    try:
        return int(main(args) or 0)
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", signal.SIGINT)
        print(f"{prog}: interrupted ({signal_name(signum)})", file=sys.stderr)
        return exit_code_of(signum)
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
        if (signum := stop_signal_received()) is not None:  # the signal's Interrupted, mangled in C++
            print(f"{prog}: interrupted ({signal_name(signum)})", file=sys.stderr)
            return exit_code_of(signum)
        print(f"{prog}: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        if not debug:
            print(f"{prog}: hint: run again with --debug for the traceback", file=sys.stderr)
        return EXIT_FAILED
    finally:
        for s, h in old.items():
            signal.signal(s, h)


class _Parser(argparse.ArgumentParser):
    """argparse, except that an option it does not know is named before a required one that is missing
    (argparse checks the required ones first: ``rpr-replay --oops`` said only that --out is missing)."""

    def parse_known_args(self, args=None, namespace=None):
        raw = list(sys.argv[1:] if args is None else args)
        unknown = [a for a in raw[:raw.index("--")] if "--" in raw] if "--" in raw else raw
        unknown = [a for a in unknown if a.startswith("-") and len(a) > 1 and not a[1].isdigit()
                   and not self._knows(a.split("=", 1)[0])]
        if unknown:
            self.error(f"unrecognized arguments: {' '.join(unknown)}")
        return super().parse_known_args(args, namespace)

    def _knows(self, option: str) -> bool:
        if option in self._option_string_actions:
            return True
        return self.allow_abbrev and option.startswith("--") and any(
            known.startswith(option) for known in self._option_string_actions)


def parser(prog: str, description: str, epilog: str | None = None) -> argparse.ArgumentParser:
    """An ArgumentParser that exits with code 2 on bad arguments and knows --debug."""
    p = _Parser(prog=prog, description=description, epilog=epilog,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    return p
