"""bench.identification runs rpr-identify on the shipped excitation's bag and reports its parts (the timing
itself is bench's, never asserted here); the identification it times is the real one."""

from __future__ import annotations

from bench import identification


def test_the_bench_identifies_the_shipped_excitation(monkeypatch, tmp_path):
    from rpr_sim.tools import scenario

    real = scenario.load_scenario

    def short(name):  # the shipped excitation, cut to 3 s: the bench's code path, not its horizon
        sc = real(name)
        sc.duration = 3.0
        return sc

    monkeypatch.setattr(scenario, "load_scenario", short)
    r = identification.run(repeats=1, work=tmp_path)
    assert r["steps"] == 3000 and r["samples"] > 100
    assert r["identify_s"] > 0 and r["read_s"] > 0 and r["condition_number"] > 1
