"""Loading robot YAML files: every error names the file and the key (rpr_sim.model.config / rpr_sim.model).

Each case edits a tmp_path copy of config/robots/rpr.yaml (or pendulum.yaml) with PyYAML.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_sim.model import load_robot
from rpr_sim.model.config import ConfigError

ROBOTS = Path(__file__).resolve().parents[2] / "config" / "robots"


@pytest.fixture(scope="module")
def rpr_data():
    return yaml.safe_load((ROBOTS / "rpr.yaml").read_text())


@pytest.fixture(scope="module")
def pendulum_data():
    return yaml.safe_load((ROBOTS / "pendulum.yaml").read_text())


def write(tmp_path: Path, data, name="robot") -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def load_error(tmp_path: Path, data, edit) -> ConfigError:
    data = copy.deepcopy(data)
    edit(data)
    path = write(tmp_path, data)
    with pytest.raises(ConfigError) as err:
        load_robot(path)
    assert str(path) in str(err.value), "the message names the file"
    assert err.value.file == str(path)
    return err.value


# --- the shipped files ---------------------------------------------------------------------------

def test_shipped_rpr_loads(rpr_data):
    model = load_robot(ROBOTS / "rpr.yaml")
    assert model.nq == 3
    assert model.joint_names == rpr_data["joints"]["names"] == ["joint1", "joint2", "joint3"]
    assert model.joint_types == ["revolute", "prismatic", "revolute"]
    np.testing.assert_allclose(model.lower, [-math.pi, -0.25, -2.0])
    np.testing.assert_allclose(model.upper, [math.pi, 0.25, 2.0])
    np.testing.assert_allclose(model.effort_limit, [60.0, 150.0, 20.0])
    np.testing.assert_allclose(model.gravity_vector, [0, 0, -9.81])


def test_a_copy_loads_like_the_original(tmp_path, rpr_data):
    """The harness below is sound: an unedited copy loads and gives the same model."""
    a, b = load_robot("rpr"), load_robot(write(tmp_path, rpr_data))
    q = np.array([0.3, 0.1, -0.4])
    np.testing.assert_array_equal(a.fk(q), b.fk(q))
    np.testing.assert_array_equal(a.mass_matrix(q), b.mass_matrix(q))


def test_shipped_pendulum_loads():
    model = load_robot("pendulum")
    assert model.nq == 1
    np.testing.assert_allclose(model.parameters(), [3.0, 2.0, -3.924])


def test_expressions_are_evaluated(tmp_path, rpr_data):
    data = copy.deepcopy(rpr_data)
    data["lengths"]["l1"] = "(1 + 3) / 10"   # 0.4, as before
    data["joints"]["position_upper"] = ["pi", "1/4", "2"]
    model = load_robot(write(tmp_path, data))
    assert model.lengths["l1"] == pytest.approx(0.4, abs=1e-15)
    np.testing.assert_allclose(model.upper, [math.pi, 0.25, 2.0], atol=1e-15)
    np.testing.assert_allclose(model.ee_position(np.zeros(3)), [0.4, 0.0, 0.61], atol=1e-15)


# --- unknown keys ----------------------------------------------------------------------------------

@pytest.mark.parametrize(("edit", "key"), [
    (lambda d: d.update(colour="red"), "colour"),
    (lambda d: d["joints"].update(stiffness=1.0), "joints.stiffness"),
    (lambda d: d["links"][1].update(colour="red"), "links[1].colour"),
    (lambda d: d["links"][2]["inertia"].update(thickness=0.01), "links[2].inertia.thickness"),
    (lambda d: d["dh"][0].update(beta=0.0), "dh[0].beta"),
], ids=["top", "joints", "links", "inertia", "dh"])
def test_unknown_key(tmp_path, rpr_data, edit, key):
    err = load_error(tmp_path, rpr_data, edit)
    assert err.key == key
    assert f"key '{key}'" in str(err) and "unknown key" in str(err)


def test_unknown_key_lists_the_known_ones(tmp_path, rpr_data):
    err = load_error(tmp_path, rpr_data, lambda d: d["links"][0]["inertia"].update(radius=0.1))
    assert "outer_radius" in str(err) and "inner_radius" in str(err)


# --- wrong values ----------------------------------------------------------------------------------

@pytest.mark.parametrize(("edit", "key", "words"), [
    (lambda d: d["links"][0].update(mass=[1, 2]), "links[0].mass", "expected a number"),
    (lambda d: d.update(name=3), "name", "expected a string"),
    (lambda d: d.update(gravity=True), "gravity", "expected a list of 3 numbers"),
    (lambda d: d["joints"].update(names="joint1"), "joints.names", "expected a list of joint names"),
    (lambda d: d["links"][0]["inertia"].update(shape="sphere"), "links[0].inertia.shape", "expected one of"),
], ids=["mass-list", "name-int", "gravity-bool", "names-string", "shape"])
def test_wrong_type(tmp_path, rpr_data, edit, key, words):
    err = load_error(tmp_path, rpr_data, edit)
    assert err.key == key
    assert words in str(err)


@pytest.mark.parametrize(("edit", "key", "words"), [
    (lambda d: d.update(gravity=[0, -9.81]), "gravity", "expected 3 numbers, got 2"),
    (lambda d: d["joints"].update(position_lower=[-1, -0.2]), "joints.position_lower",
     "expected 3 numbers, got 2"),
    (lambda d: d["joints"].update(effort_limit=[1, 2, 3, 4]), "joints.effort_limit",
     "expected 3 numbers, got 4"),
], ids=["gravity", "position_lower", "effort_limit"])
def test_wrong_vector_length(tmp_path, rpr_data, edit, key, words):
    err = load_error(tmp_path, rpr_data, edit)
    assert err.key == key
    assert words in str(err)


@pytest.mark.parametrize(("edit", "key", "words"), [
    (lambda d: d["lengths"].update(l1="2/"), "lengths.l1", "'2/' is not an arithmetic expression"),
    (lambda d: d["dh"][1].update(d="sqrt(2)"), "dh[1].d", "is not allowed"),
    (lambda d: d["dh"][2].update(d="q2 + l9"), "dh[2].d", "unknown name 'l9'"),
    (lambda d: d["dh"][1].update(theta="2*q1"), "dh[1].theta", "coefficient 1"),
    (lambda d: d["dh"][2].update(d="q1 + l2"), "dh[2].d", "q1 appears twice"),
], ids=["syntax", "call", "unknown-name", "coefficient", "repeated-joint"])
def test_bad_expression(tmp_path, rpr_data, edit, key, words):
    err = load_error(tmp_path, rpr_data, edit)
    assert err.key == key
    assert words in str(err)


@pytest.mark.parametrize("mass", [-1.0, 0.0])
def test_non_positive_mass(tmp_path, rpr_data, mass):
    err = load_error(tmp_path, rpr_data, lambda d: d["links"][1].update(mass=mass))
    assert err.key == "links[1].mass"
    assert "expected a number > 0" in str(err)


@pytest.mark.parametrize("inner", [0.030, 0.035])
def test_inner_radius_not_below_outer(tmp_path, rpr_data, inner):
    err = load_error(tmp_path, rpr_data, lambda d: d["links"][0]["inertia"].update(inner_radius=inner))
    assert err.key == "links[0].inertia.inner_radius"
    assert "outer_radius" in str(err)


def test_limits_in_the_wrong_order(tmp_path, rpr_data):
    err = load_error(tmp_path, rpr_data, lambda d: d["joints"].update(position_lower=[-1, 0.3, -2]))
    assert err.key == "joints.position_upper"
    assert "joint 2" in str(err)


def test_negative_friction(tmp_path, rpr_data):
    err = load_error(tmp_path, rpr_data, lambda d: d["joints"].update(viscous_friction=[0, -1, 0]))
    assert err.key == "joints.viscous_friction"


# --- missing keys ----------------------------------------------------------------------------------

@pytest.mark.parametrize(("edit", "key"), [
    (lambda d: d.pop("name"), "name"),
    (lambda d: d.pop("joints"), "joints"),
    (lambda d: d["links"][0].pop("mass"), "links[0].mass"),
    (lambda d: d["links"][2]["inertia"].pop("outer_radius"), "links[2].inertia.outer_radius"),
    (lambda d: d["joints"].pop("effort_limit"), "joints.effort_limit"),
    (lambda d: d["dh"][3].pop("a"), "dh[3].a"),
], ids=["name", "joints", "mass", "outer_radius", "effort_limit", "dh-a"])
def test_missing_key(tmp_path, rpr_data, edit, key):
    err = load_error(tmp_path, rpr_data, edit)
    assert err.key == key
    assert "missing required key" in str(err)


def test_wrong_number_of_links(tmp_path, rpr_data):
    err = load_error(tmp_path, rpr_data, lambda d: d["links"].pop())
    assert err.key == "links"
    assert "expected 3 links" in str(err)


def test_pendulum_inertia_below_its_point_mass(tmp_path, pendulum_data):
    # c = -G / (m g) = 0.4 m, so I must exceed m c^2 = 0.16 kg m^2
    err = load_error(tmp_path, pendulum_data, lambda d: d.update(inertia=0.1))
    assert err.key == "inertia"


# --- syntax errors and names --------------------------------------------------------------------

def test_yaml_syntax_error_gives_the_line(tmp_path):
    lines = (ROBOTS / "rpr.yaml").read_text().splitlines()
    index = next(i for i, line in enumerate(lines) if line.startswith("name:"))
    lines[index] = "name: rpr: oops"
    path = tmp_path / "broken.yaml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError) as err:
        load_robot(path)
    message = str(err.value)
    assert str(path) in message
    assert f"line {index + 1}," in message
    assert "invalid YAML" in message


def test_top_level_must_be_a_mapping(tmp_path):
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping") as err:
        load_robot(path)
    assert str(path) in str(err.value)


def test_missing_file(tmp_path):
    path = tmp_path / "absent.yaml"
    with pytest.raises(ConfigError, match="file not found") as err:
        load_robot(path)
    assert str(path) in str(err.value)


def test_unknown_robot_name_lists_the_available_ones():
    with pytest.raises(ConfigError) as err:
        load_robot("no_such_robot")
    message = str(err.value)
    assert "no robot named 'no_such_robot'" in message
    available = message.split("available:")[1]
    for name in sorted(p.stem for p in ROBOTS.glob("*.yaml")):
        assert name in available
