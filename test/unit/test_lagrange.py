"""An independent Lagrangian model of the RPR arm (section 2.1-2.2), in numpy only, against rpr_sim.model.

Nothing here comes from Pinocchio or from rpr_sim.model: the DH table, masses, lengths and inertia
shapes are read from config/robots/rpr.yaml with PyYAML, the frames are a DH product written here, and

    B(q) = Σ m_i J_P^iᵀ J_P^i + J_O^iᵀ R_i I_i R_iᵀ J_O^i          (eq 2.1)
    U(q) = −Σ m_i g₀ᵀ p_i                                        (eq 2.2)
    g = ∂U/∂q (central differences),  c_ijk = ½(∂b_ij/∂q_k + ∂b_ik/∂q_j − ∂b_jk/∂q_i) (differences of B).

The links, as model.py documents them: the centre of mass is the middle of each link; link 1 is a
hollow cylinder from joint 1 to joint 2 (length l1), link 2 a square bar of length l2 that slides with
q2 and ends at joint 3, link 3 a hollow cylinder from joint 3 to the end effector (length l3).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from robotkit import dh, rot_log, rot_z, trans

from rpr_sim.model import load_robot

RPR_YAML = Path(__file__).resolve().parents[2] / "config" / "robots" / "rpr.yaml"


@pytest.fixture(scope="module")
def rpr():
    return load_robot("rpr")


@pytest.fixture(scope="module")
def spec():
    return yaml.safe_load(RPR_YAML.read_text())


@pytest.fixture(scope="module")
def lag(spec):
    return Lagrangian.from_yaml(spec)


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def random_q(model, rng, n):
    return rng.uniform(model.lower, model.upper, size=(n, model.nq))


# --- numpy kinematics --------------------------------------------------------------------------

def number(expr, names):
    """A YAML scalar: a number or an arithmetic expression in pi, the lengths and q1..q3."""
    if isinstance(expr, int | float):
        return float(expr)
    return float(eval(str(expr), {"__builtins__": {}}, {"pi": math.pi, **names}))  # our own config file


def hollow_cylinder(m, ro, ri, L, axis):
    """About the COM, in link axes, with the cylinder along ``axis`` (0 = x, 2 = z)."""
    axial = 0.5 * m * (ro**2 + ri**2)
    transverse = m * (3 * (ro**2 + ri**2) + L**2) / 12
    d = np.full(3, transverse)
    d[axis] = axial
    return np.diag(d)


def square_bar(m, w, L, axis):
    axial = m * (w**2 + w**2) / 12
    transverse = m * (L**2 + w**2) / 12
    d = np.full(3, transverse)
    d[axis] = axial
    return np.diag(d)


def _joint_frame_pose(k, c):
    """The COM at c in body k's joint frame, and that frame's rotation."""
    def pose(q, F, Bf):
        return Bf[k][:3, 3] + Bf[k][:3, :3] @ c, Bf[k][:3, :3]
    return pose


class Lagrangian:
    """The arm's dynamics from eq 2.1-2.2. Each link: mass, inertia about its COM in link axes, and
    ``pose(q, F, Bf) -> (p_com, R_link)`` from the DH frames F and the bodies' joint frames Bf."""

    def __init__(self, spec, links):
        self.lengths = {k: number(v, {}) for k, v in spec["lengths"].items()}
        self.rows = spec["dh"]
        self.g0 = np.array([float(v) for v in spec["gravity"]])
        self.links = links
        # which rows carry a joint, and of which kind
        self.joints = []
        for r, row in enumerate(self.rows):
            for key, kind in (("theta", "revolute"), ("d", "prismatic")):
                if isinstance(row[key], str) and any(f"q{i}" in row[key] for i in (1, 2, 3)):
                    self.joints.append((r, kind))
        assert [k for _, k in self.joints] == ["revolute", "prismatic", "revolute"]

    def frames(self, q):
        """F[0] = base, F[r + 1] = F[r] A_r(q): the DH frames, F[-1] the end effector."""
        names = {**self.lengths, "q1": q[0], "q2": q[1], "q3": q[2]}
        F = [np.eye(4)]
        for row in self.rows:
            F.append(F[-1] @ dh(*(number(row[k], names) for k in ("a", "alpha", "d", "theta"))))
        return F

    def body_frames(self, q, F):
        """Frames fixed to each moving body: the frame before the joint's row, moved by the joint."""
        return [F[r] @ (rot_z(q[k]) if kind == "revolute" else trans(z=q[k]))
                for k, (r, kind) in enumerate(self.joints)]

    def poses(self, q):
        F = self.frames(q)
        Bf = self.body_frames(q, F)
        return F, [link["pose"](q, F, Bf) for link in self.links]

    def partial_jacobians(self, q):
        """[(J_P, J_O)] of each link's COM, by the geometric formulas (z_j x (p - o_j), z_j)."""
        F, poses = self.poses(q)
        out = []
        for i, (p, _) in enumerate(poses):
            JP, JO = np.zeros((3, 3)), np.zeros((3, 3))
            for j, (r, kind) in enumerate(self.joints[: i + 1]):
                z, o = F[r][:3, 2], F[r][:3, 3]
                if kind == "revolute":
                    JP[:, j] = np.cross(z, p - o)
                    JO[:, j] = z
                else:
                    JP[:, j] = z
            out.append((JP, JO))
        return out

    def B(self, q):
        _, poses = self.poses(q)
        B = np.zeros((3, 3))
        for link, (_, R), (JP, JO) in zip(self.links, poses, self.partial_jacobians(q), strict=True):
            B += link["m"] * JP.T @ JP + JO.T @ R @ link["I"] @ R.T @ JO
        return B

    def U(self, q):
        _, poses = self.poses(q)
        return -sum(link["m"] * self.g0 @ p for link, (p, _) in zip(self.links, poses, strict=True))

    def g(self, q, h=1e-6):
        return np.array([(self.U(q + h * e) - self.U(q - h * e)) / (2 * h) for e in np.eye(3)])

    def dB(self, q, h=1e-5):
        """dB[k] = ∂B/∂q_k by central differences."""
        return np.array([(self.B(q + h * e) - self.B(q - h * e)) / (2 * h) for e in np.eye(3)])

    def christoffel(self, q):
        dB = self.dB(q)
        c = np.zeros((3, 3, 3))
        for i in range(3):
            for j in range(3):
                for k in range(3):
                    c[i, j, k] = 0.5 * (dB[k][i, j] + dB[j][i, k] - dB[i][j, k])
        return c

    def C(self, q, qd):
        return np.einsum("ijk,k->ij", self.christoffel(q), qd)

    def T(self, q, qd, h=1e-6):
        """Eq 2.1's sum ½ m ṗᵀṗ + ½ ωᵀ R I Rᵀ ω, with ṗ and ω by differences along q(t) = q + t q̇."""
        _, now = self.poses(q)
        _, plus = self.poses(q + h * qd)
        _, minus = self.poses(q - h * qd)
        T = 0.0
        for link, (_, R), (pp, Rp), (pm, Rm) in zip(self.links, now, plus, minus, strict=True):
            v = (pp - pm) / (2 * h)
            w = rot_log(Rp @ Rm.T) / (2 * h)
            T += 0.5 * link["m"] * v @ v + 0.5 * w @ R @ link["I"] @ R.T @ w
        return T

    # --- the two ways of filling in the links ---------------------------------------------------
    @classmethod
    def from_yaml(cls, spec):
        """Masses and inertia shapes from the YAML; COMs at the link middles (see the module doc)."""
        L = {k: number(v, {}) for k, v in spec["lengths"].items()}
        l1, l2, l3 = L["l1"], L["l2"], L["l3"]
        links_yaml = spec["links"]
        assert [lk["com"] for lk in links_yaml] == ["middle"] * 3
        shapes = [lk["inertia"] for lk in links_yaml]
        m = [float(lk["mass"]) for lk in links_yaml]
        assert [s["shape"] for s in shapes] == ["hollow_cylinder", "bar", "hollow_cylinder"]
        assert shapes[1]["width"] == shapes[1]["height"]
        # F[1]: joint 1's frame, F[2]: joint 2's (end of link 1), F[3]: joint 3's, F[4]: end effector
        links = [
            {"m": m[0], "I": hollow_cylinder(m[0], shapes[0]["outer_radius"], shapes[0]["inner_radius"],
                                             l1, 0),
             # link 1 runs along x of F[2] from o1 to o2
             "pose": lambda q, F, Bf: (0.5 * (F[1][:3, 3] + F[2][:3, 3]), F[2][:3, :3])},
            {"m": m[1], "I": square_bar(m[1], shapes[1]["width"], l2, 2),
             # the bar lies along z of F[2] and ends at joint 3: its middle is l2/2 back from o3
             "pose": lambda q, F, Bf: (F[3][:3, 3] - 0.5 * l2 * F[2][:3, 2], F[2][:3, :3])},
            {"m": m[2], "I": hollow_cylinder(m[2], shapes[2]["outer_radius"], shapes[2]["inner_radius"],
                                             l3, 0),
             # link 3 runs along x of the end-effector frame from o3 to the end effector
             "pose": lambda q, F, Bf: (0.5 * (F[3][:3, 3] + F[4][:3, 3]), F[4][:3, :3])},
        ]
        return cls(spec, links)

    @classmethod
    def from_joint_frame_parameters(cls, spec, theta):
        """Links given by 10 parameters each in their joint frame: m, m c, inertia about the origin
        (Ixx Ixy Iyy Ixz Iyz Izz), as rpr_sim.model.parameters() documents."""
        links = []
        for k in range(3):
            t = theta[10 * k: 10 * k + 10]
            m, c = t[0], t[1:4] / t[0]
            Ixx, Ixy, Iyy, Ixz, Iyz, Izz = t[4:10]
            I_o = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
            I_com = I_o - m * (c @ c * np.eye(3) - np.outer(c, c))  # parallel axis theorem
            links.append({"m": m, "I": I_com, "pose": _joint_frame_pose(k, c)})
        return cls(spec, links)


# --- the derivation's own sanity ----------------------------------------------------------------

def test_link_geometry_is_what_the_module_doc_says(lag, rng, rpr):
    l1, l2, l3 = lag.lengths["l1"], lag.lengths["l2"], lag.lengths["l3"]
    for q in random_q(rpr, rng, 20):
        F = lag.frames(q)
        o = [f[:3, 3] for f in F]
        np.testing.assert_allclose(o[2] - o[1], l1 * F[2][:3, 0], atol=1e-14)           # link 1 along x2
        np.testing.assert_allclose(o[3] - o[2], (q[1] + l2) * F[2][:3, 2], atol=1e-14)  # slider along z2
        np.testing.assert_allclose(o[4] - o[3], l3 * F[4][:3, 0], atol=1e-14)           # link 3 along x_ee


def test_partial_jacobians_vs_finite_differences(lag, rng, rpr):
    h = 1e-6
    for q in random_q(rpr, rng, 10):
        Js = lag.partial_jacobians(q)
        for e_j, j in zip(np.eye(3), range(3), strict=True):
            _, plus = lag.poses(q + h * e_j)
            _, minus = lag.poses(q - h * e_j)
            for (JP, JO), (pp, Rp), (pm, Rm) in zip(Js, plus, minus, strict=True):
                np.testing.assert_allclose(JP[:, j], (pp - pm) / (2 * h), atol=1e-8)
                np.testing.assert_allclose(JO[:, j], rot_log(Rp @ Rm.T) / (2 * h), atol=1e-8)


def test_gravity_by_differences_equals_the_jacobian_form(lag, rng, rpr):
    """g = −Σ m J_Pᵀ g₀: a second derivation of ∂U/∂q."""
    for q in random_q(rpr, rng, 10):
        g = -sum(link["m"] * JP.T @ lag.g0 for link, (JP, _) in zip(lag.links, lag.partial_jacobians(q),
                                                                      strict=True))
        np.testing.assert_allclose(lag.g(q), g, atol=1e-8)


# --- against the model ----------------------------------------------------------------------------

def test_mass_matrix_matches_lagrangian(lag, rpr, rng):
    for q in random_q(rpr, rng, 30):
        np.testing.assert_allclose(rpr.mass_matrix(q), lag.B(q), atol=1e-12)


def test_gravity_matches_lagrangian(lag, rpr, rng):
    for q in random_q(rpr, rng, 30):
        np.testing.assert_allclose(rpr.gravity(q), lag.g(q), atol=1e-6)


def test_coriolis_matches_christoffel(lag, rpr, rng):
    for q in random_q(rpr, rng, 20):
        qd = rng.uniform(-3, 3, 3)
        C = lag.C(q, qd)
        np.testing.assert_allclose(rpr.coriolis_matrix(q, qd), C, atol=1e-6)
        assert np.max(np.abs(C)) > 1e-2  # not trivially zero


def test_energies_match_lagrangian(lag, rpr, rng):
    for q in random_q(rpr, rng, 20):
        qd = rng.uniform(-3, 3, 3)
        T_formula = lag.T(q, qd)
        assert rpr.kinetic_energy(q, qd) == pytest.approx(T_formula, rel=1e-7, abs=1e-9)
        assert rpr.kinetic_energy(q, qd) == pytest.approx(0.5 * qd @ lag.B(q) @ qd, rel=1e-12)
        assert rpr.potential_energy(q) == pytest.approx(lag.U(q), rel=1e-12, abs=1e-12)


def test_newton_euler_equals_lagrange_equations(lag, rpr, rng):
    """RNEA τ(q, q̇, q̈) = B q̈ + C q̇ + g with B, C, g of the Lagrangian (frictionless YAML)."""
    assert not np.any(rpr.viscous_friction) and not np.any(rpr.coulomb_friction)
    for q in random_q(rpr, rng, 20):
        qd, qdd = rng.uniform(-3, 3, 3), rng.uniform(-5, 5, 3)
        expected = lag.B(q) @ qdd + lag.C(q, qd) @ qd + lag.g(q)
        np.testing.assert_allclose(rpr.inverse_dynamics(q, qd, qdd), expected, atol=1e-6)


# --- the report's section 2.3 numbers --------------------------------------------------------------

REPORT_POSE = np.array([math.pi / 4, -0.1, 0.0])   # found to reproduce the report's numbers
REPORT_TORQUE = np.array([8.1298, 18.0355, 0.0])   # "[8.1298, 18.0355, 0] for the 3 joints"


def test_report_masses(spec):
    assert [lk["mass"] for lk in spec["links"]] == [2.0, 2.0, 0.6]  # "with a mass of [2, 2, 0.6]"


@pytest.mark.parametrize("method", ["gravity", "rnea", "lagrange"])
def test_static_torques_of_section_2_3(method, rpr, lag):
    zero = np.zeros(3)
    tau = {"gravity": lambda: rpr.gravity(REPORT_POSE),
           "rnea": lambda: rpr.inverse_dynamics(REPORT_POSE, zero, zero),
           "lagrange": lambda: lag.g(REPORT_POSE)}[method]()
    np.testing.assert_allclose(tau, REPORT_TORQUE, atol=1e-4)


# --- random inertial parameters ----------------------------------------------------------------------

def random_physical_parameters(rng):
    """10 parameters per link in its joint frame from a random mass, COM and SPD inertia."""
    theta = []
    for _ in range(3):
        m = rng.uniform(0.3, 3.0)
        c = rng.uniform(-0.2, 0.2, 3)
        A = rng.normal(scale=0.1, size=(3, 3))
        I_com = A @ A.T + 1e-3 * np.eye(3)
        I_o = I_com + m * (c @ c * np.eye(3) - np.outer(c, c))
        theta += [m, *(m * c), I_o[0, 0], I_o[0, 1], I_o[1, 1], I_o[0, 2], I_o[1, 2], I_o[2, 2]]
    return np.array(theta + list(rng.uniform(0.0, 2.0, 3)))


def test_model_parameters_are_the_yaml_links(spec, rpr, rng):
    """The shipped parameters, fed through the joint-frame Lagrangian, give the YAML-geometry B and g."""
    other = Lagrangian.from_joint_frame_parameters(spec, rpr.parameters())
    lag = Lagrangian.from_yaml(spec)
    for q in random_q(rpr, rng, 10):
        np.testing.assert_allclose(other.B(q), lag.B(q), atol=1e-12)
        np.testing.assert_allclose(other.g(q), lag.g(q), atol=1e-7)


def test_with_parameters_matches_lagrangian_for_random_parameters(spec, rpr, rng):
    for _ in range(3):
        theta = random_physical_parameters(rng)
        model = rpr.with_parameters(theta)
        lag = Lagrangian.from_joint_frame_parameters(spec, theta)
        for q in random_q(rpr, rng, 5):
            qd = rng.uniform(-2, 2, 3)
            np.testing.assert_allclose(model.mass_matrix(q), lag.B(q), atol=1e-12)
            np.testing.assert_allclose(model.gravity(q), lag.g(q), atol=1e-6)
            np.testing.assert_allclose(model.coriolis_matrix(q, qd), lag.C(q, qd), atol=1e-6)
            assert np.max(np.abs(model.mass_matrix(q) - rpr.mass_matrix(q))) > 1e-3  # a different arm
