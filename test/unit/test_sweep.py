"""rpr-sweep without Dask: the sweep file's validation (each bad file fails before any run, one line naming
the key, exit 2), the points of a grid and of a seeded random or Latin-hypercube sample, the scenario
overrides, the table's streaming and resume, and one run's metrics in memory against the same run's bag."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_sim.model.config import ConfigError, config_dir, load_yaml
from rpr_sim.tools import sweep as S
from rpr_sim.tools.scenario import apply_overrides, key_parts, load_scenario

SHIPPED = sorted(p.stem for p in (config_dir() / "sweeps").glob("*.yaml"))


def write(tmp_path: Path, data: dict, name: str = "study.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def pd_sweep(**changes) -> dict:
    """A small valid sweep of joint_pd_gravity, with ``changes`` on top (None removes a key)."""
    data = {"description": "test", "scenario": "joint_pd_gravity", "set": {"duration": 0.3},
            "vary": {"controller.params.KP[0]": {"values": [50.0, 100.0]}},
            "metrics": {"settling": "joint_error.joint1.settling_time", "rms": "joint_error.joint1.rms"}}
    for k, v in changes.items():
        if v is None:
            data.pop(k, None)
        else:
            data[k] = v
    return data


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_sweep_loads(name):
    sweep = S.load_sweep(name, probe=False)  # its metrics: test/scenarios/test_sweeps.py (a probe can take 10 s)
    assert sweep.points() and len(sweep.columns) == len(set(sweep.columns))


# --- bad sweep files: exit 2, one line naming the key, nothing run ------------------------------------

BAD = {
    "unknown scenario key": (dict(vary={"controller.params.KPP": {"values": [1.0]}}), "controller.params.KPP"),
    "unknown top-level key": (dict(vary={"environmnet.stiffness": {"values": [1.0]}}), "environmnet"),
    "an index past the vector": (dict(vary={"controller.params.KP[7]": {"values": [1.0]}}),
                                 "controller.params.KP[7]"),
    "a value out of its range": (dict(vary={"controller.params.KP[0]": {"values": [-5.0]}}),
                                 "controller.params.KP[0]"),
    "empty values": (dict(vary={"controller.params.KP[0]": {"values": []}}), "vary.controller.params.KP[0]"),
    "empty range": (dict(sample={"method": "random", "runs": 3},
                         vary={"controller.params.KP[0]": {"range": [10.0, 10.0]}}), "range"),
    "a range on a grid": (dict(vary={"controller.params.KP[0]": {"range": [1.0, 2.0]}}), "range"),
    "a linspace of no points": (dict(vary={"controller.params.KP[0]": {"linspace": [1.0, 2.0, 0]}}), "linspace"),
    "no vary": (dict(vary={}), "vary"),
    "unknown sweep key": (dict(varry={}), "varry"),
    "unknown method": (dict(sample={"method": "sobol"}), "sample.method"),
    "a metric no run produces": (dict(metrics={"x": "experiment.no_such_metric"}), "metrics.x"),
    "a metric that is a mapping": (dict(metrics={"x": "joint_error.joint1"}), "metrics.x"),
    "a metric past a list": (dict(metrics={"x": "max_abs_effort[9]"}), "metrics.x"),
    "a bad set key": (dict(set={"duration": -1.0}), "set.duration"),
    "an unknown base scenario": (dict(scenario="no_such_scenario"), "scenario"),
    "a derived column of unknown names": (dict(derived={"d": "rms - nope"}), "derived.d"),
    "a criterion on no column": (dict(criterion={"column": "nope", "max": 1.0}), "criterion.column"),
    "a set that is no mapping": (dict(set=[1, 2]), "set"),
    "a sample that is no mapping": (dict(sample=[1]), "sample"),
    "a key varied and set": (dict(set={"controller.params.KP[0]": 5.0}), "set.controller.params.KP[0]"),
    "a column name taken": (dict(metrics={"status": "joint_error.joint1.rms"}), "metrics.status"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_sweep_file_fails_before_any_run_with_one_line_naming_the_key(case, tmp_path, capsys):
    changes, key = BAD[case]
    path = write(tmp_path, pd_sweep(**changes))
    out = tmp_path / "out"
    code = S.run_cli("rpr-sweep", S._main, [str(path), "--out", str(out), "--workers", "1"])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rpr-sweep: error: "), err
    assert key in lines[0], lines[0]
    assert not out.exists()  # nothing started, nothing written


def test_bad_arguments_exit_2(tmp_path, capsys):
    path = write(tmp_path, pd_sweep())
    for args in (["--workers", "0"], ["--resume", "--fresh"], ["--workers", "2", "--scheduler", "tcp://x:1"],
                 ["--runs-per-task", "0"], ["--runs-per-task", "two"], ["--start-method", "thread"],
                 ["--start-method", "spawn", "--scheduler", "tcp://x:1"]):
        with pytest.raises(SystemExit) as exc:
            S._main([str(path), *args])
        assert exc.value.code == 2, args
    assert S.run_cli("rpr-sweep", S._main, ["no_such_sweep"]) == 2
    assert "no sweep named 'no_such_sweep'" in capsys.readouterr().err


def test_an_existing_table_is_kept_unless_resume_or_fresh(tmp_path, capsys):
    sweep = S.load_sweep(write(tmp_path, pd_sweep()))
    out = tmp_path / "out"
    out.mkdir()
    (out / S.TABLE).write_text("run\n")
    with pytest.raises(ConfigError, match="--resume"):
        S.run_sweep(sweep, out, workers=1, quiet=True)
    with pytest.raises(ConfigError, match="holds another sweep"):  # no state: not this sweep's table
        S.run_sweep(sweep, out, workers=1, resume=True, quiet=True)
    assert (out / S.TABLE).read_text() == "run\n"  # nothing lost


def test_runs_go_several_to_a_task_in_process_fewer_at_the_end_and_one_on_the_graph():
    sizes = S.task_sizes(200, 2, graph=False)
    assert sum(sizes) == 200 and max(sizes) == S.MAX_RUNS_PER_TASK and sizes[-4:] == [1, 1, 1, 1]
    assert sizes == sorted(sizes, reverse=True)  # the long tasks first: the workers finish together
    assert len(sizes) < 200 / 3
    assert S.task_sizes(8, 2, graph=False) == [2, 2, 1, 1, 1, 1]
    assert S.task_sizes(0, 4, graph=False) == []
    assert S.task_sizes(10, 1, graph=False, runs_per_task=4) == [4, 4, 2]
    assert S.task_sizes(5, 2, graph=True) == [1] * 5  # each graph run takes seconds
    assert S.task_sizes(5, 2, graph=True, runs_per_task=2) == [2, 2, 1]


def test_a_task_of_several_runs_gives_their_rows_in_order(tmp_path):
    sweep = S.load_sweep(write(tmp_path, pd_sweep()), probe=False)
    tasks = S.tasks_of(sweep, None)
    rows = S.run_points(tasks)
    assert [r["run"] for r in rows] == [0, 1] and all(r["status"] == "ok" for r in rows)
    assert [r["controller.params.KP[0]"] for r in rows] == [50.0, 100.0]
    assert rows[1]["rms"] == S.run_point(tasks[1])["rms"]


# --- points ------------------------------------------------------------------------------------------

def test_a_grid_is_the_product_of_its_axes_last_key_fastest(tmp_path):
    sweep = S.load_sweep(write(tmp_path, pd_sweep(vary={
        "controller.params.KP[0]": {"values": [50.0, 100.0]},
        "controller.params.KD[0]": {"linspace": [10.0, 20.0, 3]}})), probe=False)
    pts = sweep.points()
    assert pts == [{"controller.params.KP[0]": kp, "controller.params.KD[0]": kd}
                   for kp in (50.0, 100.0) for kd in (10.0, 15.0, 20.0)]


@pytest.mark.parametrize("method", ["random", "latin_hypercube"])
def test_a_sample_is_seeded_and_in_its_ranges(tmp_path, method):
    data = pd_sweep(sample={"method": method, "runs": 20, "seed": 5}, vary={
        "controller.params.KP[0]": {"range": [10.0, 1000.0], "log": True},
        "controller.params.KD[0]": {"range": [1.0, 3.0]},
        "initial.q[2]": {"values": [0.0, 0.1]}})
    a = S.load_sweep(write(tmp_path, data), probe=False).points()
    assert a == S.load_sweep(write(tmp_path, data), probe=False).points()  # the seed decides
    other = S.load_sweep(write(tmp_path, {**data, "sample": {**data["sample"], "seed": 6}}), probe=False).points()
    assert a != other
    kp = np.array([p["controller.params.KP[0]"] for p in a])
    kd = np.array([p["controller.params.KD[0]"] for p in a])
    assert len(a) == 20 and np.all((kp >= 10) & (kp < 1000)) and np.all((kd >= 1) & (kd < 3))
    assert {p["initial.q[2]"] for p in a} <= {0.0, 0.1}
    if method == "latin_hypercube":  # one sample in each of the 20 equal strata, on each axis
        assert sorted(np.floor((np.log(kp) - np.log(10)) / (np.log(1000) - np.log(10)) * 20).astype(int)) == \
            list(range(20))
        assert sorted(np.floor((kd - 1.0) / 2.0 * 20).astype(int)) == list(range(20))


def test_integer_ranges_give_whole_numbers_with_both_ends(tmp_path):
    axis = S.Axis("x", low=3, high=5, integer=True)
    got = {axis.at(u) for u in np.linspace(0, 0.999999, 301)}
    assert got == {3, 4, 5}


# --- overrides -----------------------------------------------------------------------------------------

def test_overrides_set_elements_and_new_keys_and_leave_the_base_alone():
    base = load_yaml(config_dir() / "scenarios" / "joint_pd_gravity.yaml")
    before = yaml.safe_dump(base)
    got = apply_overrides(base, {"controller.params.KP[1]": 7.0, "controller.params.C_extra": 1,
                                 "physics.dt": 0.002})
    assert got["controller"]["params"]["KP"] == [100, 7.0, 5]
    assert got["controller"]["params"]["C_extra"] == 1 and got["physics"]["dt"] == 0.002
    assert yaml.safe_dump(base) == before
    assert key_parts("a.b[2][0].c") == ["a", "b", 2, 0, "c"]
    for bad in ("a..b", "a.[1]", "1a", "a[x]"):
        with pytest.raises(ValueError):
            key_parts(bad)
    sc = load_scenario("joint_pd_gravity", {"controller.params.KD[0]": 33.0, "duration": 0.5})
    assert sc.controller_params["KD"] == [33.0, 80, 0.5] and sc.steps == 500
    assert sc.raw["controller"]["params"]["KD"][0] == 33.0


# --- the table ---------------------------------------------------------------------------------------

def test_the_table_streams_rows_drops_a_cut_line_and_sorts(tmp_path):
    t = S.Table(tmp_path / "t.csv", ["run", "x", "status", "wall_time"])
    t.open(fresh=True)
    for i in (2, 0):
        t.append({"run": i, "x": 0.1 * i, "status": "ok", "wall_time": 1.0})
    t.close()
    with open(t.path, "a") as f:
        f.write("1,0.1,o")  # a kill in the middle of a row
    rows = t.read()
    assert sorted(rows) == [0, 2]
    assert t.path.read_text().endswith("\n")
    t.sort()
    assert [r["run"] for r in S.read_table(t.path)] == [0, 2]
    assert S.read_table(t.path)[1]["x"] == 0.2  # repr round-trips
    with pytest.raises(ConfigError, match="columns differ"):
        S.Table(t.path, ["run", "y", "status", "wall_time"]).read()


def test_a_run_that_raises_is_a_row_with_its_error(tmp_path):
    sweep = S.load_sweep(write(tmp_path, pd_sweep()), probe=False)
    task = S.tasks_of(sweep, None)[0]
    row = S.run_point({**task, "metrics": {"m": "joint_error.joint1.nope"}})
    assert row["status"] == "error" and "nope" in row["error"] and row["error"].startswith("KeyError")
    assert row["wall_time"] > 0 and row["controller.params.KP[0]"] == 50.0
    row = S.run_point({**task, "fixed": {"duration": 0.3, "controller.params.KD[0]": -1.0}})
    assert row["status"] == "error" and "KD" in row["error"]


def test_criterion_and_derived_columns():
    c = {"column": "e", "abs_max": 0.5, "min": -0.2}
    assert [S.meets(c, v) for v in (0.0, 0.5, -0.3, 0.6, math.nan, "x", None)] == \
        [True, True, False, False, False, False, False]
    assert S.derive("a - 2 * b", {"a": 5.0, "b": 1.0}, {"a": "", "b": ""}) == 3.0
    assert math.isnan(S.derive("a - b", {"a": 5.0, "b": "x"}, {"a": "", "b": ""}))


# --- metrics in memory = metrics of the bag -------------------------------------------------------------

def _comparable(m: dict) -> dict:
    return {k: v for k, v in m.items() if k not in ("messages", "wall_time", "real_time_factor")}


@pytest.mark.parametrize("scenario,overrides", [
    ("joint_pd_gravity", {"duration": 0.3}),
    ("force_p", {"duration": 0.3}),  # a contact model, a force reference, the controller's labels
    ("op_pd_gravity", {"duration": 0.2}),  # a cartesian reference
])
def test_metrics_from_memory_equal_the_metrics_of_the_runs_bag(scenario, overrides, tmp_path):
    path = config_dir() / "scenarios" / f"{scenario}.yaml"
    base = load_yaml(path)
    in_memory = S.run_metrics(str(path), base, overrides)
    from_bag = S.run_metrics(str(path), base, overrides, bag_dir=tmp_path / "bag")
    assert (tmp_path / "bag").is_dir()
    a, b = _comparable(in_memory), _comparable(from_bag)
    assert a.keys() == b.keys()
    np.testing.assert_equal(a, b)


def test_bags_are_kept_only_when_asked(tmp_path):
    sweep = S.load_sweep(write(tmp_path, pd_sweep()), probe=False)
    with_bag, without = (S.run_point({**S.tasks_of(sweep, tmp_path / name, bags=bags)[1]})
                         for name, bags in (("kept", True), ("none", False)))
    assert with_bag["status"] == without["status"] == "ok"
    assert with_bag["rms"] == without["rms"] and S._cell(with_bag["settling"]) == S._cell(without["settling"])
    assert (tmp_path / "kept" / "runs" / "00001" / "bag" / "metadata.yaml").is_file()
    assert not (tmp_path / "none").exists()
