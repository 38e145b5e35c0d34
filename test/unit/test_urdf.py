"""rpr-urdf: the URDF written from a robot YAML builds, in Pinocchio, the model the YAML builds (B, g, fk,
Jacobian to 1e-12 on random states), with the joint types, limits and inertials of the model, the
frames of rpr_sim.nodes.tf, and simple visuals; and the CLI behaves (help, one-line errors, exit codes)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from rpr_sim.model import load_robot
from rpr_sim.model.urdf import urdf_from_model, urdf_from_robot
from rpr_sim.nodes.tf import TfTree
from rpr_sim.tools.urdf_cli import main

ROBOTS = ["rpr", "pendulum"]
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
TOL = 1e-12


def urdf_model(text: str, gravity) -> pin.Model:
    m = pin.buildModelFromXML(text)
    m.gravity = pin.Motion(np.asarray(gravity, dtype=float), np.zeros(3))  # URDF has no gravity
    return m


def sym(B: np.ndarray) -> np.ndarray:
    return np.triu(B) + np.triu(B, 1).T


def compare(model, um: pin.Model, states: int = 50, seed: int = 0) -> float:
    """The largest difference in B, g, n(q, q̇), fk(ee) and J(ee) between the two models."""
    ud = um.createData()
    ee = um.getFrameId("ee")
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(states):
        q = rng.uniform(model.lower, model.upper)
        qd = rng.normal(size=model.nq)
        pin.framesForwardKinematics(um, ud, q)
        T_u = ud.oMf[ee].homogeneous.copy()
        J_u = pin.computeFrameJacobian(um, ud, q, ee, LWA)
        diffs = [sym(pin.crba(um, ud, q)) - model.mass_matrix(q),
                 pin.computeGeneralizedGravity(um, ud, q) - model.gravity(q),
                 pin.nonLinearEffects(um, ud, q, qd) - model.nonlinear_effects(q, qd),
                 T_u - model.fk(q), J_u - model.jacobian(q)]
        worst = max(worst, *(float(np.abs(d).max()) for d in diffs))
    return worst


@pytest.mark.parametrize("robot", ROBOTS)
def test_urdf_builds_the_yaml_model_in_pinocchio(robot):
    model = load_robot(robot)
    um = urdf_model(urdf_from_robot(robot), model.gravity_vector)
    assert um.nq == model.nq and um.nv == model.pin_model.nv
    assert [um.names[i] for i in range(1, um.njoints)] == model.joint_names
    assert [um.joints[i].shortname() for i in range(1, um.njoints)] == \
        [model.pin_model.joints[i].shortname() for i in range(1, model.pin_model.njoints)]
    assert compare(model, um) < TOL


@pytest.mark.parametrize("robot", ROBOTS)
def test_urdf_limits_inertials_and_friction_are_the_model_s(robot):
    model = load_robot(robot)
    um = urdf_model(urdf_from_robot(robot), model.gravity_vector)
    np.testing.assert_array_equal(um.lowerPositionLimit, model.lower)
    np.testing.assert_array_equal(um.upperPositionLimit, model.upper)
    np.testing.assert_array_equal(um.velocityLimit, model.velocity_limit)
    np.testing.assert_array_equal(um.effortLimit, model.effort_limit)
    np.testing.assert_array_equal(um.damping, model.viscous_friction)
    np.testing.assert_array_equal(um.friction, model.coulomb_friction)
    for j in range(1, model.pin_model.njoints):
        a, b = um.inertias[j], model.pin_model.inertias[j]
        assert a.mass == b.mass
        np.testing.assert_allclose(a.lever, b.lever, rtol=0, atol=TOL)
        np.testing.assert_allclose(a.inertia, b.inertia, rtol=0, atol=TOL)


def test_the_comparison_sees_a_wrong_urdf():
    """Negative control: the same check on a URDF with link2 0.1 kg heavier, or joint1 1 mm higher, fails."""
    model = load_robot("rpr")
    text = urdf_from_robot("rpr")
    at = text.index('<mass value="2.0"/>', text.index('<link name="link2">'))  # link2's mass
    heavier = text[:at] + '<mass value="2.1"/>' + text[at + len('<mass value="2.0"/>'):]
    assert compare(model, urdf_model(heavier, model.gravity_vector), states=5) > 1e-4
    higher = text.replace('<origin xyz="0 0 0.15" rpy="1.5707963267948966 0 0"/>',
                          '<origin xyz="0 0 0.151" rpy="1.5707963267948966 0 0"/>')
    assert higher != text
    assert compare(model, urdf_model(higher, model.gravity_vector), states=5) > 1e-4


def test_rpr_urdf_structure():
    root = ET.fromstring(urdf_from_robot("rpr"))
    assert root.tag == "robot" and root.get("name") == "rpr"
    links = {ln.get("name"): ln for ln in root.findall("link")}
    assert set(links) == {"base_link", "link1", "link2", "link3", "ee"}
    joints = root.findall("joint")
    assert [(j.get("name"), j.get("type")) for j in joints] == [
        ("joint1", "revolute"), ("joint2", "prismatic"), ("joint3", "revolute"), ("ee_joint", "fixed")]
    assert [(j.find("parent").get("link"), j.find("child").get("link")) for j in joints] == [
        ("base_link", "link1"), ("link1", "link2"), ("link2", "link3"), ("link3", "ee")]
    for j in joints[:3]:
        limit = j.find("limit")
        assert limit is not None and all(limit.get(k) is not None for k in ("effort", "velocity", "lower", "upper"))
        assert float(limit.get("lower")) < float(limit.get("upper"))
        assert j.find("axis") is not None and j.find("origin") is not None
    for name in ("link1", "link2", "link3"):
        inertial = links[name].find("inertial")
        assert inertial is not None
        assert float(inertial.find("mass").get("value")) > 0
        assert inertial.find("origin").get("xyz")
        I = inertial.find("inertia")
        assert all(I.get(k) is not None for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
    geoms = [g[0].tag for ln in links.values() for v in ln.findall("visual") for g in v.findall("geometry")]
    assert "cylinder" in geoms and "box" in geoms
    # sized from the link lengths: link1's body is a cylinder of length l1, link2's a box of length l2
    m = load_robot("rpr")
    body = {v.get("name"): v.find("geometry")[0] for ln in links.values() for v in ln.findall("visual")}
    assert body["link1_body"].tag == "cylinder" and float(body["link1_body"].get("length")) == pytest.approx(
        m.lengths["l1"])
    assert body["link2_body"].tag == "box" and float(body["link2_body"].get("size").split()[2]) == pytest.approx(
        m.lengths["l2"])
    assert body["link3_body"].tag == "cylinder" and float(body["link3_body"].get("length")) == pytest.approx(
        m.lengths["l3"])
    materials = {mat.get("name") for mat in root.findall("material")}
    used = {v.find("material").get("name") for ln in links.values() for v in ln.findall("visual")}
    assert used <= materials


@pytest.mark.parametrize("robot", ROBOTS)
def test_urdf_links_are_the_tf_frames(robot):
    model = load_robot(robot)
    root = ET.fromstring(urdf_from_model(model))
    links = [ln.get("name") for ln in root.findall("link")]
    assert sorted(links) == sorted(TfTree(model).frames)
    assert "ee" in links and "base_link" in links


def check_urdf() -> str | None:
    """urdfdom's checker: the venv's (the cmeel-urdfdom wheel Pinocchio depends on) or one on PATH."""
    here = Path(sys.executable).parent / "check_urdf"
    return str(here) if here.exists() else shutil.which("check_urdf")


@pytest.mark.skipif(check_urdf() is None, reason="urdfdom's check_urdf is not installed")
@pytest.mark.parametrize("robot", ROBOTS)
def test_urdfdom_parses_it(robot, tmp_path):
    path = tmp_path / f"{robot}.urdf"
    path.write_text(urdf_from_robot(robot))
    proc = subprocess.run([check_urdf(), str(path)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Successfully Parsed XML" in proc.stdout
    assert "root Link: base_link" in proc.stdout


def run_main(args, capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(args)
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def test_cli_writes_the_file(tmp_path, capsys):
    out = tmp_path / "rpr.urdf"
    code, _, err = run_main(["config/robots/rpr.yaml", "-o", str(out)], capsys)
    assert code == 0, err
    assert out.read_text() == urdf_from_robot("rpr")
    code, stdout, _ = run_main(["pendulum"], capsys)
    assert code == 0 and stdout == urdf_from_robot("pendulum")


def test_cli_help_and_errors(tmp_path, capsys):
    code, stdout, _ = run_main(["--help"], capsys)
    assert code == 0 and "rpr-urdf" in stdout and "--output" in stdout
    for args, needle in ((["no_such_robot"], "no robot named 'no_such_robot'"),
                         ([str(tmp_path / "missing.yaml")], "file not found"),
                         (["rpr", "-o", str(tmp_path / "no" / "dir" / "x.urdf")], "cannot write"),
                         ([], "the following arguments are required")):
        code, stdout, err = run_main(args, capsys)
        assert code == 2, (args, err)
        assert needle in err, err
        assert "Traceback" not in err
        if args:
            assert len(err.strip().splitlines()) == 1, err
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\ntype: dh\ngravity: [0, 0, -9.81]\n")
    code, _, err = run_main([str(bad)], capsys)
    assert code == 2 and "bad.yaml" in err and len(err.strip().splitlines()) == 1
