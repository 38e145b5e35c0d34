"""A payload on the last link (robot YAML `payload:`) and a robot that extends another (`base:`).

The dynamics are checked against an independent derivation: the payload is a point mass plus a
rotational inertia riding on the end-effector frame of rpr.yaml's own kinematics, so
g_payload(q) - g_rpr(q) = dU/dq with U = -m g0ᵀ p_c(q) (central differences), and
B_payload(q) - B_rpr(q) = m J_cᵀ J_c + J_ωᵀ R I Rᵀ J_ω (J_c by central differences of p_c).
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_sim.model import load_robot
from rpr_sim.model.config import ConfigError

ROBOTS = Path(__file__).resolve().parents[2] / "config" / "robots"
PAYLOAD = {"name": "tool", "mass": 0.2, "com": [0.04, 0.01, 0.015], "inertia": [5.333e-5, 1.3333e-4, 1.3333e-4]}


def write(tmp_path: Path, data, name="robot") -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def payload_robot(tmp_path: Path, **payload) -> Path:
    return write(tmp_path, {"base": "rpr", "name": "carrier", "payload": {**PAYLOAD, **payload}})


def load_error(path: Path) -> ConfigError:
    with pytest.raises(ConfigError) as err:
        load_robot(path)
    assert str(path) in str(err.value), "the message names the file"
    assert "\n" not in str(err.value)
    return err.value


# --- the shipped file ------------------------------------------------------------------------------

def test_shipped_rpr_payload_is_rpr_with_a_payload_of_a_fifth_to_two_fifths_of_the_last_link():
    arm, carrier = load_robot("rpr"), load_robot("rpr_payload")
    spec = yaml.safe_load((ROBOTS / "rpr_payload.yaml").read_text())
    assert spec["base"] == "rpr" and carrier.name == "rpr_payload"
    link3 = yaml.safe_load((ROBOTS / "rpr.yaml").read_text())["links"][2]["mass"]
    assert 0.2 * link3 <= spec["payload"]["mass"] <= 0.4 * link3
    assert np.linalg.norm(spec["payload"]["com"]) > 0.01, "an offset centre of mass"
    # everything but the last body's inertia is rpr's
    for attr in ("joint_names", "joint_types", "lower", "upper", "effort_limit", "velocity_limit",
                 "viscous_friction", "coulomb_friction", "gravity_vector"):
        np.testing.assert_array_equal(getattr(carrier, attr), getattr(arm, attr), err_msg=attr)
    q = np.array([0.3, 0.1, -0.7])
    np.testing.assert_array_equal(carrier.fk(q), arm.fk(q))
    theta_a, theta_c = arm.parameters(), carrier.parameters()
    np.testing.assert_array_equal(theta_c[:20], theta_a[:20])
    assert theta_c[20] == pytest.approx(theta_a[20] + spec["payload"]["mass"], abs=1e-15)


def _payload_com(arm, q: np.ndarray, com: np.ndarray) -> np.ndarray:
    T = arm.fk(q)
    return T[:3, :3] @ com + T[:3, 3]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_payload_dynamics_match_a_point_mass_plus_inertia_on_the_end_effector(tmp_path, seed):
    arm = load_robot("rpr")
    rng = np.random.default_rng(seed)
    com = rng.uniform(-0.05, 0.05, 3)
    a, b, c = rng.uniform(0.02, 0.1, 3)  # a box of 0.3 kg, turned at random: a valid inertia
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    inertia = Q @ np.diag(0.3 / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])) @ Q.T
    carrier = load_robot(payload_robot(tmp_path, mass=0.3, com=com.tolist(), inertia=inertia.tolist()))
    q = rng.uniform(arm.lower * 0.8, arm.upper * 0.8)
    g0 = arm.gravity_vector
    h = 1e-6

    def potential(x):
        return -0.3 * g0 @ _payload_com(arm, x, com)

    dU = np.array([(potential(q + h * e) - potential(q - h * e)) / (2 * h) for e in np.eye(3)])
    np.testing.assert_allclose(carrier.gravity(q) - arm.gravity(q), dU, atol=1e-8)
    Jc = np.column_stack([(_payload_com(arm, q + h * e, com) - _payload_com(arm, q - h * e, com)) / (2 * h)
                          for e in np.eye(3)])
    Jw = arm.jacobian(q)[3:]
    R = arm.fk(q)[:3, :3]
    expected = 0.3 * Jc.T @ Jc + Jw.T @ R @ inertia @ R.T @ Jw
    np.testing.assert_allclose(carrier.mass_matrix(q) - arm.mass_matrix(q), expected, atol=1e-9)


def test_a_full_3x3_inertia_and_its_diagonal_form_agree(tmp_path):
    diag = load_robot(payload_robot(tmp_path, inertia=[1e-4, 2e-4, 2.5e-4]))
    full = load_robot(write(tmp_path, {"base": "rpr", "name": "c2", "payload": {
        **PAYLOAD, "inertia": [[1e-4, 0, 0], [0, 2e-4, 0], [0, 0, 2.5e-4]]}}, name="full"))
    np.testing.assert_array_equal(diag.parameters(), full.parameters())


def test_a_robot_without_base_may_carry_a_payload_too(tmp_path):
    data = yaml.safe_load((ROBOTS / "rpr.yaml").read_text())
    data["payload"] = dict(PAYLOAD)
    model = load_robot(write(tmp_path, data))
    np.testing.assert_allclose(model.parameters(), load_robot("rpr_payload").parameters(), rtol=0, atol=1e-15)


# --- bad payloads: one line naming the file and the key ------------------------------------------

@pytest.mark.parametrize(("edit", "key", "words"), [
    ({"mass": 0.0}, "payload.mass", "> 0"),
    ({"mass": -0.2}, "payload.mass", "> 0"),
    ({"mass": "heavy"}, "payload.mass", "heavy"),
    ({"com": [0.0, 0.1]}, "payload.com", "3 numbers"),
    ({"com": [0.0, "nan", 0.0]}, "payload.com", ""),
    ({"inertia": [1e-4, -1e-4, 1e-4]}, "payload.inertia", "positive definite"),
    ({"inertia": [1e-4, 1e-4, 0.0]}, "payload.inertia", "positive definite"),
    ({"inertia": [1e-4, 1e-4, 3e-4]}, "payload.inertia", "triangle inequality"),
    ({"inertia": [[1e-4, 5e-5, 0], [0, 1e-4, 0], [0, 0, 1e-4]]}, "payload.inertia", "symmetric"),
    ({"inertia": [[1e-4, 0], [0, 1e-4]]}, "payload.inertia", "3x3"),
    ({"colour": "red"}, "payload.colour", "unknown key"),
])
def test_a_bad_payload_names_its_key(tmp_path, edit, key, words):
    err = load_error(payload_robot(tmp_path, **edit))
    assert err.key == key, str(err)
    assert words in str(err)


def test_a_payload_without_mass_names_the_missing_key(tmp_path):
    data = {"base": "rpr", "name": "c", "payload": {k: v for k, v in PAYLOAD.items() if k != "mass"}}
    err = load_error(write(tmp_path, data))
    assert err.key == "payload.mass" and "missing" in str(err)


def test_a_pendulum_has_no_payload(tmp_path):
    data = yaml.safe_load((ROBOTS / "pendulum.yaml").read_text())
    data["payload"] = dict(PAYLOAD)
    err = load_error(write(tmp_path, data))
    assert err.key == "payload" and "unknown key" in str(err)


# --- base: -------------------------------------------------------------------------------------------

@pytest.mark.parametrize(("base", "words"), [
    ("no_such_robot", "no robot named 'no_such_robot'"),
    (3, "expected a robot name"),
    ("", "expected a robot name"),
])
def test_a_bad_base_names_the_key(tmp_path, base, words):
    err = load_error(write(tmp_path, {"base": base, "name": "c"}))
    assert err.key == "base" and words in str(err), str(err)


def test_a_robot_is_not_its_own_base_and_a_base_has_no_base(tmp_path):
    err = load_error(write(tmp_path, {"base": str(tmp_path / "robot.yaml"), "name": "c"}))
    assert "its own base" in str(err)
    write(tmp_path, {"base": "rpr", "name": "middle"}, name="middle")
    err = load_error(write(tmp_path, {"base": str(tmp_path / "middle.yaml"), "name": "c"}))
    assert "has a base itself" in str(err)


def test_an_error_in_the_base_names_the_base_file_and_its_key(tmp_path):
    data = yaml.safe_load((ROBOTS / "rpr.yaml").read_text())
    bad = copy.deepcopy(data)
    bad["links"][2]["mass"] = -1.0
    base = write(tmp_path, bad, name="broken_base")
    err = load_error(write(tmp_path, {"base": str(base), "name": "c", "payload": PAYLOAD}))
    assert err.key == "base" and str(base) in str(err) and "links[2].mass" in str(err), str(err)


def test_the_keys_of_a_robot_override_its_base(tmp_path):
    model = load_robot(write(tmp_path, {"base": "rpr", "name": "heavy", "gravity": [0, 0, -9.0]}))
    assert model.name == "heavy"
    np.testing.assert_array_equal(model.gravity_vector, [0, 0, -9.0])
    np.testing.assert_array_equal(model.effort_limit, load_robot("rpr").effort_limit)


def test_an_edited_base_is_read_again(tmp_path):
    data = yaml.safe_load((ROBOTS / "rpr.yaml").read_text())
    base = write(tmp_path, data, name="base_arm")
    child = write(tmp_path, {"base": str(base), "name": "c"}, name="child")
    assert load_robot(child).effort_limit[0] == 60.0
    data["joints"]["effort_limit"][0] = 61.0
    import os
    base.write_text(yaml.safe_dump(data, sort_keys=False))
    os.utime(base, ns=(base.stat().st_atime_ns, base.stat().st_mtime_ns + 10**9))
    assert load_robot(child).effort_limit[0] == 61.0
