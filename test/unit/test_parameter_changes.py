"""rpr-report's list of parameter changes, from a synthetic /parameter_events list: each change has its
node, parameter, the value before (from a declaration or an earlier change in the bag, else the node's
params file, else unknown), the value after, and its time with the clock it was read on. The expected
rows are written out by hand from the events below."""

from __future__ import annotations

from pathlib import Path

import yaml

from rpr_interfaces import wire as W
from rpr_sim.tools import report

S = 1_000_000_000


def value(kind: int, field: str, v) -> dict:
    return {"type": kind, field: v}


def dbl(v: float) -> dict:
    return value(3, "double_value", v)


def dbls(v: list[float]) -> dict:
    return value(8, "double_array_value", v)


def event(stamp_ns: int, node: str, new=(), changed=(), deleted=()) -> dict:
    return {"stamp": stamp_ns, "node": node, "new_parameters": [{"name": n, "value": v} for n, v in new],
            "changed_parameters": [{"name": n, "value": v} for n, v in changed],
            "deleted_parameters": [{"name": n, "value": {"type": 0}} for n in deleted]}


EVENTS = [  # (log time, event) as the recorder logs them: at its newest sim time
    (0, event(0, "/plant", new=[("dt", dbl(0.001)), ("mode", value(4, "string_value", "lockstep"))])),
    (2 * S, event(2 * S, "/joint_pd_gravity", changed=[("KP", dbls([800.0, 4000.0, 80.0]))])),
    (3 * S, event(3 * S + 5, "/joint_pd_gravity", changed=[("KP", dbls([1.0, 2.0, 3.0])),
                                                          ("integral", value(1, "bool_value", True))])),
    # the plant runs on the wall clock: its stamp is no sim time
    (4 * S, event(1_800_000_000 * S, "/plant", changed=[("dt", dbl(0.002))], deleted=["mode"])),
]
STARTED_WITH = {"joint_pd_gravity": {"KP": [400.0, 2000.0, 40.0], "KD": [40.0, 120.0, 4.0]}}


def test_each_change_has_its_old_value_new_value_and_time():
    changes = report.parameter_changes(EVENTS, STARTED_WITH, end_ns=5 * S)
    got = [(c["node"], c["parameter"], c["old"], c["new"], c["old_from"], c["deleted"], c["stamp_s"], c["clock"],
            c["logged_at_s"]) for c in changes]
    assert got == [
        ("/joint_pd_gravity", "KP", [400.0, 2000.0, 40.0], [800.0, 4000.0, 80.0], "params file", False, 2.0, "sim",
         2.0),
        ("/joint_pd_gravity", "KP", [800.0, 4000.0, 80.0], [1.0, 2.0, 3.0], "changed", False, 3.000000005, "sim", 3.0),
        ("/joint_pd_gravity", "integral", None, True, None, False, 3.000000005, "sim", 3.0),  # declared unseen
        ("/plant", "dt", 0.001, 0.002, "declared", False, 1_800_000_000.0, "wall", 4.0),
        ("/plant", "mode", "lockstep", None, "declared", True, 1_800_000_000.0, "wall", 4.0),
    ]


def test_the_events_are_taken_in_log_time_order_and_decoded_messages_work_too():
    decoded = [(t, W.decode("rcl_interfaces/msg/ParameterEvent", W.encode("rcl_interfaces/msg/ParameterEvent", e)))
               for t, e in reversed(EVENTS)]
    assert report.parameter_changes(decoded, STARTED_WITH, 5 * S) == report.parameter_changes(EVENTS, STARTED_WITH,
                                                                                               5 * S)


def test_the_table_and_no_changes():
    assert report.format_parameter_changes([]) == ["no parameter changes"]
    assert report.format_parameter_changes([], markdown=True) == ["no parameter changes"]
    changes = report.parameter_changes(EVENTS, STARTED_WITH, 5 * S)
    text = report.format_parameter_changes(changes)
    assert text[0].startswith("parameter changes (5;")
    assert text[1].split() == ["node", "parameter", "old", "->", "new", "t", "[s]", "clock"]
    assert text[2].split() == ["/joint_pd_gravity", "KP", "[400,", "2000,", "40]", "->", "[800,", "4000,", "80]",
                               "2", "sim"]
    assert "? -> True" in text[4]
    assert "lockstep -> (deleted)" in text[6] and "wall (recorded at sim time 4 s)" in text[6]
    md = report.format_parameter_changes(changes, markdown=True)
    assert md[0] == "| node | parameter | old -> new | t [s] | clock |" and len(md) == 2 + 5
    assert md[2] == "| /joint_pd_gravity | KP | [400, 2000, 40] -> [800, 4000, 80] | 2 | sim |"


def test_the_params_files_of_a_run(tmp_path: Path):
    params = tmp_path / "params"
    params.mkdir()
    (params / "joint_pd_gravity.yaml").write_text(yaml.safe_dump(
        {"joint_pd_gravity": {"ros__parameters": {"KP": [400.0, 2000.0, 40.0]}}}))
    (params / "broken.yaml").write_text("{not: yaml: at all")
    (params / "other.yaml").write_text("- a list\n")
    assert report.params_files(params) == {"joint_pd_gravity": {"KP": [400.0, 2000.0, 40.0]}}
    assert report.params_files(tmp_path / "none") == {}


def test_parameter_values_of_every_type():
    cases = [(value(0, "bool_value", False), None), (value(1, "bool_value", True), True),
             (value(2, "integer_value", 7), 7), (dbl(0.5), 0.5), (value(4, "string_value", "x"), "x"),
             (value(5, "byte_array_value", b"\x01\x02"), [1, 2]), (value(6, "bool_array_value", [True]), [True]),
             (value(7, "integer_array_value", [1, 2]), [1, 2]), (dbls([1.5]), [1.5]),
             (value(9, "string_array_value", ["a", "b"]), ["a", "b"])]
    for v, want in cases:
        assert report.parameter_value(v) == want, v
        msg = W.decode("rcl_interfaces/msg/ParameterValue", W.encode("rcl_interfaces/msg/ParameterValue", v))
        assert report.parameter_value(msg) == want, v
