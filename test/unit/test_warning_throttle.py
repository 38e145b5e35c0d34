"""rpr_sim.nodes.common.WarningThrottle: the warning throttle of the plant and the controller nodes."""

from __future__ import annotations

from rpr_sim.nodes.common import WarningThrottle


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_the_first_ones_pass_then_one_a_period_with_the_count_so_far():
    clock = FakeClock()
    w = WarningThrottle(first=3, period=1.0, clock=clock)
    assert [w.message("a", "bad") for _ in range(3)] == ["bad", "bad", "bad"]
    assert w.message("a", "bad") is None                  # 4th, same instant: throttled
    clock.now += 0.999
    assert w.message("a", "bad") is None                  # within the period of the 3rd
    clock.now += 0.001
    assert w.message("a", "bad") == "bad (6 so far)"      # the suppressed ones are counted
    assert w.message("a", "bad") is None
    assert w.counts == {"a": 7}


def test_each_kind_has_its_own_count_and_period():
    clock = FakeClock()
    w = WarningThrottle(first=1, period=1.0, clock=clock)
    assert w.message("a", "x") == "x"
    assert w.message("a", "x") is None
    assert w.message("b", "y") == "y"                     # another kind is not hidden by the first
    clock.now += 1.0
    assert w.message("b", "y") == "y (2 so far)"
    assert w.counts == {"a": 2, "b": 2}
