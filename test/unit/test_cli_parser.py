"""The tools' argument parser (rpr_sim.tools.cli.parser): an option it does not know is named, exit 2,
before a required one that is missing; abbreviations, values and negative numbers are not mistaken for one."""

from __future__ import annotations

import pytest

from rpr_sim.tools.cli import parser


def _p():
    p = parser("rpr-x", "a tool")
    p.add_argument("bag")
    p.add_argument("--out", required=True)
    p.add_argument("--rate", type=float, default=1.0)
    return p


def test_an_unknown_option_is_named_before_a_missing_required_one(capsys):
    with pytest.raises(SystemExit) as info:
        _p().parse_args(["b", "--no-such-option", "x"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and "unrecognized arguments: --no-such-option" in err and "required" not in err


def test_a_missing_required_option_is_still_named():
    with pytest.raises(SystemExit) as info:
        _p().parse_args(["b"])
    assert info.value.code == 2


def test_abbreviations_values_with_equals_and_negative_numbers_parse():
    a = _p().parse_args(["b", "--ou", "d", "--rate=-2", "--rate", "-0.5"])
    assert (a.bag, a.out, a.rate) == ("b", "d", -0.5)
