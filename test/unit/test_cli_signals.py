"""A stop signal that arrives inside a call into C++ (pybind11) can come out as another exception:
run_cli still reports it as the stop, with its exit code, and a run with no signal still fails."""

from __future__ import annotations

import os
import signal

from rpr_sim.tools.cli import EXIT_FAILED, Interrupted, run_cli, stop_signal_received


def test_an_exception_that_replaced_a_stop_signal_exits_with_the_signals_code(capsys):
    def main(_argv):
        try:
            os.kill(os.getpid(), signal.SIGTERM)  # run_cli's handler raises Interrupted here
        except Interrupted:
            raise RuntimeError("Unable to convert call argument '0' to Python object") from None
        raise AssertionError("the handler did not run")

    assert run_cli("prog", main, []) == 128 + signal.SIGTERM
    assert stop_signal_received() == signal.SIGTERM
    assert "prog: interrupted (SIGTERM)" in capsys.readouterr().err


def test_without_a_stop_signal_the_same_exception_is_a_failure(capsys):
    def main(_argv):
        raise RuntimeError("Unable to convert call argument '0' to Python object")

    assert run_cli("prog", main, []) == EXIT_FAILED
    assert stop_signal_received() is None
    assert "prog: error: RuntimeError" in capsys.readouterr().err
