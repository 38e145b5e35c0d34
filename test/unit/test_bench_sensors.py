"""bench.sensors runs both variants on the same arm: the sensors' plant publishes readings, the other its
state (the timing itself is bench's, never asserted here)."""

from __future__ import annotations

from bench import sensors
from rpr_sim.model import load_robot


def test_the_bench_times_both_variants_and_reports_the_difference():
    r = sensors.run(load_robot("rpr"), steps=5, windows=2)
    assert r["on_us"] > 0 and r["off_us"] > 0
    assert r["ratio"] == r["on_us"] / r["off_us"] and r["added_us"] == r["on_us"] - r["off_us"]
