"""The sensors (rpr_sim.world.sensors): noise and encoder rounding on what the plant publishes, never on
its state; the scenario's `sensors:` section, its presets and their errors; core_loop with sensors
gives the same bag twice.

The expected readings are rebuilt from the documented stream (numpy's PCG64 seeded with the seed,
3n + 6 standard normals a step in the order q, q̇, τ, h_e), not from the code under test.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_sim.model import load_robot
from rpr_sim.model.config import ConfigError, config_dir
from rpr_sim.tools import core_loop
from rpr_sim.tools.plan import plan_of
from rpr_sim.tools.scenario import load_scenario
from rpr_sim.world.plant import Plant
from rpr_sim.world.sensors import KEYS, SensorError, Sensors, SensorSpec, load_preset

SPEC = dict(position_std=[1e-3, 2e-4, 3e-3], velocity_std=[0.01, 0.02, 0.03], effort_std=[0.1, 0.2, 0.3],
            force_std=[0.4, 0.5, 0.6], torque_std=[0.07, 0.08, 0.09])


def spec(**values) -> SensorSpec:
    return SensorSpec.create(3, seed=values.pop("seed", 7), **{**SPEC, **values})


def expected_noise(seed: int, steps: int, n: int = 3) -> np.ndarray:
    """The documented stream: steps x (3n + 6) standard normals of PCG64(seed)."""
    return np.random.Generator(np.random.PCG64(seed)).standard_normal((steps, 3 * n + 6))


# --- the readings ----------------------------------------------------------------------------------

def test_the_readings_are_the_state_plus_the_documented_stream_times_sigma():
    sensors = Sensors(spec())
    q, qd, tau, h = np.array([0.1, 0.2, 0.3]), np.array([1.0, -1.0, 0.5]), np.array([5.0, 6.0, 7.0]), np.arange(6.0)
    z = expected_noise(7, 50)
    for k in range(50):
        qm, qdm, taum, hm = sensors.measure(q, qd, tau, h)
        np.testing.assert_array_equal(qm, q + np.array(SPEC["position_std"]) * z[k, 0:3])
        np.testing.assert_array_equal(qdm, qd + np.array(SPEC["velocity_std"]) * z[k, 3:6])
        np.testing.assert_array_equal(taum, tau + np.array(SPEC["effort_std"]) * z[k, 6:9])
        np.testing.assert_array_equal(hm, h + np.array(SPEC["force_std"] + SPEC["torque_std"]) * z[k, 9:15])
    np.testing.assert_array_equal(q, [0.1, 0.2, 0.3]), "the inputs are not modified"


def test_the_noise_has_zero_mean_and_the_given_standard_deviation():
    sensors = Sensors(spec(seed=11))
    zero3, zero6 = np.zeros(3), np.zeros(6)
    readings = np.array([np.concatenate(sensors.measure(zero3, zero3, zero3, zero6)) for _ in range(20000)])
    sigma = np.concatenate([SPEC[k] for k in ("position_std", "velocity_std", "effort_std", "force_std",
                                              "torque_std")])
    np.testing.assert_allclose(readings.std(axis=0), sigma, rtol=0.03)  # 20000 samples: 0.5 % sampling error
    assert np.all(np.abs(readings.mean(axis=0)) < 0.03 * sigma)
    corr = np.corrcoef(readings.T)
    assert np.max(np.abs(corr - np.eye(15))) < 0.03, "the channels are independent"


def test_encoders_round_to_their_resolution_after_the_noise():
    r = np.array([2 * np.pi / 2**17, 1e-6, 0.0])  # joint 3 not quantised
    sensors = Sensors(spec(encoder_resolution=r.tolist(), seed=5))
    z = expected_noise(5, 200)
    rng = np.random.default_rng(0)
    for k in range(200):
        q = rng.uniform(-1, 1, 3)
        qm = sensors.measure(q, np.zeros(3), np.zeros(3), np.zeros(6))[0]
        noisy = q + np.array(SPEC["position_std"]) * z[k, :3]
        counts = qm[:2] / r[:2]
        np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)
        assert np.all(np.abs(qm[:2] - noisy[:2]) <= r[:2] / 2 * (1 + 1e-9))
        assert qm[2] == noisy[2]


def test_an_encoder_without_noise_gives_whole_counts_of_the_state():
    sensors = Sensors(SensorSpec.create(3, encoder_resolution=[0.01, 0.001, 0.1]))
    qm, qdm, taum, hm = sensors.measure(np.array([0.123, -0.0456, 0.26]), np.ones(3), np.ones(3), np.ones(6))
    np.testing.assert_allclose(qm, [0.12, -0.046, 0.3], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(np.concatenate([qdm, taum, hm]), np.ones(12))


def test_a_channel_turned_off_leaves_the_other_channels_noise_as_it_was():
    a, b = Sensors(spec()), Sensors(spec(velocity_std=0.0, force_std=0.0))
    state = (np.full(3, 0.2), np.full(3, 0.1), np.full(3, 2.0), np.full(6, 1.0))
    for _ in range(20):
        ra, rb = a.measure(*state), b.measure(*state)
        np.testing.assert_array_equal(ra[0], rb[0])
        np.testing.assert_array_equal(ra[2], rb[2])
        np.testing.assert_array_equal(rb[1], state[1])
        np.testing.assert_array_equal(rb[3][:3], state[3][:3])
        np.testing.assert_array_equal(ra[3][3:], rb[3][3:])


# --- in the plant: readings published, state untouched ----------------------------------------------

def _plants(sensors: SensorSpec):
    model = load_robot("rpr")
    q0 = np.array([0.1, 0.05, -0.2])
    return (Plant(model, q0, np.zeros(3), dt=0.001), Plant(model, q0, np.zeros(3), dt=0.001, sensors=sensors))


def test_the_plant_integrates_its_state_and_publishes_its_readings():
    plain, noisy = _plants(spec(seed=3, encoder_resolution=[1e-4, 1e-6, 1e-4]))
    tau = np.array([3.0, 20.0, 0.5])
    for _ in range(100):
        plain.apply(tau)
        noisy.apply(tau)
    np.testing.assert_array_equal(noisy.q, plain.q)
    np.testing.assert_array_equal(noisy.qd, plain.qd)
    o, p = noisy.outputs(), plain.outputs()
    assert not np.array_equal(o.q, p.q) and not np.array_equal(o.qd, p.qd)
    assert not np.array_equal(o.effort, p.effort) and not np.array_equal(o.ee_wrench, p.ee_wrench)
    np.testing.assert_array_equal(o.true_q, plain.q)
    np.testing.assert_array_equal(o.ee_transform, p.ee_transform)  # /ee_pose: the true pose
    np.testing.assert_array_equal(o.ee_twist, p.ee_twist)
    assert o.ee_floats() == p.ee_floats()
    assert np.max(np.abs(o.q - p.q)) < 1e-2 and np.max(np.abs(o.effort - tau)) < 2.0


def test_a_state_read_twice_is_one_measurement_and_each_step_draws_once():
    plain, noisy = _plants(spec(seed=9))
    z = expected_noise(9, 4)
    first = noisy.outputs()
    again = noisy.outputs()  # a state sent again (the plant node's resend)
    np.testing.assert_array_equal(first.q, again.q)
    np.testing.assert_array_equal(first.q, plain.q + np.array(SPEC["position_std"]) * z[0, :3])
    for k in (1, 2, 3):
        noisy.apply(np.zeros(3))
        plain.apply(np.zeros(3))
        np.testing.assert_array_equal(noisy.outputs().effort, np.array(SPEC["effort_std"]) * z[k, 6:9])


def test_a_spec_of_zeros_is_no_sensor_at_all():
    _, zeros = _plants(SensorSpec.create(3, seed=4))
    assert zeros.sensors is None
    assert zeros.outputs().q is zeros.q  # the state itself, as without sensors


def test_a_spec_for_another_number_of_joints_is_refused():
    with pytest.raises(ValueError, match="expected 3 joints"):
        Plant(load_robot("rpr"), np.zeros(3), np.zeros(3), dt=0.001, sensors=SensorSpec.create(1, effort_std=1.0))


# --- SensorSpec.create: the values the plant node's parameters give ------------------------------

@pytest.mark.parametrize(("values", "key", "words"), [
    ({"effort_std": [0.1, -0.1, 0.0]}, "effort_std", ">= 0"),
    ({"position_std": [0.1, 0.1]}, "position_std", "3 numbers"),
    ({"force_std": [0.1, 0.1]}, "force_std", "3 numbers"),
    ({"torque_std": [float("nan")]}, "torque_std", "finite"),
    ({"velocity_std": "loud"}, "velocity_std", "3 numbers"),
    ({"bias": [0.0]}, "bias", "unknown sensor key"),
    ({"seed": -1}, "seed", "integer"),
    ({"seed": True}, "seed", "integer"),
    ({"seed": 1.5}, "seed", "integer"),
])
def test_bad_sensor_values_name_their_key(values, key, words):
    with pytest.raises(SensorError) as err:
        SensorSpec.create(3, **values)
    assert err.value.key == key and words in str(err.value), str(err.value)


# --- presets and the scenario section ------------------------------------------------------------

def test_the_default_preset_is_readable_from_config_and_sensible():
    spec = load_preset("default", 3)
    raw = yaml.safe_load((config_dir() / "sensors" / "default.yaml").read_text())
    assert spec.preset == "default" and spec.enabled
    np.testing.assert_array_equal(spec.effort_std, raw["effort_std"])
    limits = load_robot("rpr").effort_limit
    assert np.all(np.array(spec.effort_std) > 0) and np.all(np.array(spec.effort_std) < 0.01 * limits)
    assert all(0 < r < 1e-3 for r in spec.encoder_resolution)
    assert all(x > 0 for key in KEYS[1:] for x in getattr(spec, key))


def scenario(tmp_path: Path, sensors, duration=0.2, name="sensed", **more) -> Path:
    data = yaml.safe_load((config_dir() / "scenarios" / "demo.yaml").read_text())
    data.update(duration=duration, **more)
    if sensors is not None:
        data["sensors"] = sensors
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_a_scenario_takes_a_preset_and_overrides_its_keys(tmp_path):
    sc = load_scenario(scenario(tmp_path, {"preset": "default", "seed": 42, "effort_std": [1.0, 2.0, 3.0]}))
    default = load_preset("default", 3)
    assert sc.sensors.seed == 42 and sc.sensors.effort_std == (1.0, 2.0, 3.0)
    assert sc.sensors.position_std == default.position_std and sc.sensors.force_std == default.force_std


def test_a_scenario_without_sensors_or_with_all_zeros_has_none(tmp_path):
    assert load_scenario(scenario(tmp_path, None)).sensors is None
    assert load_scenario(scenario(tmp_path, {"seed": 3, "effort_std": 0.0}, name="zeros")).sensors is None
    assert load_scenario("demo").sensors is None


@pytest.mark.parametrize(("sensors", "key", "words"), [
    ({"preset": "loud"}, "sensors.preset", "no sensor named 'loud'"),
    ({"preset": 3}, "sensors.preset", "expected a string"),
    ({"effort_std": [0.1, -0.2, 0.0]}, "sensors.effort_std", ">= 0"),
    ({"effort_std": [0.1, 0.2]}, "sensors.effort_std", "expected 3 numbers"),
    ({"force_std": [0.1, 0.2]}, "sensors.force_std", "expected 3 numbers"),
    ({"encoder_resolution": "fine"}, "sensors.encoder_resolution", "fine"),
    ({"seed": -2}, "sensors.seed", ">= 0"),
    ({"seed": 0.5}, "sensors.seed", "integer"),
    ({"seed": 2**64}, "sensors.seed", "<="),
    ({"noise": 1.0}, "sensors.noise", "unknown key"),
    ("default", "sensors", "mapping"),
])
def test_a_bad_sensors_section_names_its_key(tmp_path, sensors, key, words):
    path = scenario(tmp_path, sensors)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert err.value.key == key and str(path) in str(err.value) and words in str(err.value), str(err.value)


def test_an_error_in_a_preset_file_names_the_preset_file_and_its_key(tmp_path):
    preset = tmp_path / "mine.yaml"
    preset.write_text("effort_std: [0.1, 0.1, -1]\n")
    with pytest.raises(ConfigError) as err:
        load_scenario(scenario(tmp_path, {"preset": str(preset)}))
    assert err.value.file == str(preset) and err.value.key == "effort_std", str(err.value)


def test_the_plant_params_carry_the_sensors_only_when_there_are_sensors(tmp_path):
    on = plan_of(load_scenario(scenario(tmp_path, {"preset": "default", "seed": 5}))).node("plant").params
    off = plan_of(load_scenario(scenario(tmp_path, None, name="plain"))).node("plant").params
    assert not any(k.startswith("sensor_") for k in off)
    assert on["sensor_seed"] == 5
    assert on["sensor_effort_std"] == list(load_preset("default", 3).effort_std)
    assert {k: v for k, v in on.items() if not k.startswith("sensor_") and k != "summary_file"} == \
        {k: v for k, v in off.items() if k != "summary_file"}


# --- core_loop: the same bag twice, another with another seed ------------------------------------

def _bag_bytes(directory: Path) -> bytes:
    return b"".join(p.read_bytes() for p in sorted(directory.glob("*.mcap")))


def test_core_loop_with_a_seed_writes_the_same_bag_twice_and_another_seed_another(tmp_path):
    path = scenario(tmp_path, {"preset": "default", "seed": 1})
    sc = load_scenario(path)
    for name in ("a", "b"):  # the same folder name: the bag's file names are in its metadata
        core_loop.run(sc, tmp_path / name / "bag")
    assert _bag_bytes(tmp_path / "a" / "bag") == _bag_bytes(tmp_path / "b" / "bag")
    other = load_scenario(scenario(tmp_path, {"preset": "default", "seed": 2}, name="other"))
    core_loop.run(other, tmp_path / "c" / "bag")
    assert _bag_bytes(tmp_path / "c" / "bag") != _bag_bytes(tmp_path / "a" / "bag")


def test_core_loop_records_the_readings_and_the_controller_answers_them(tmp_path):
    from rpr_sim.tools.report import load_run

    noisy = core_loop.run(load_scenario(scenario(tmp_path, {"preset": "default", "seed": 1})), tmp_path / "n")
    plain = core_loop.run(load_scenario(scenario(tmp_path, None, name="plain")), tmp_path / "p")
    a, b = load_run(tmp_path / "n"), load_run(tmp_path / "p")
    r = load_preset("default", 3).encoder_resolution
    counts = a.q[:, 0] / r[0]
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)  # whole encoder counts
    assert not np.array_equal(a.effort, b.effort)
    both = ~np.isnan(a.command) & ~np.isnan(b.command)
    assert not np.array_equal(a.command[both], b.command[both])
    assert np.max(np.abs(noisy.final_q - plain.final_q)) < 5e-3  # the noise is small; the arm tracks


@pytest.mark.parametrize(("sensors", "key"), [({"preset": "default", "seed": -3}, "sensors.seed"),
                                              ({"preset": "default", "effort_std": [1, 2]}, "sensors.effort_std")])
def test_rpr_run_refuses_a_bad_sensors_section_with_one_line_and_exit_2(tmp_path, sensors, key):
    import subprocess

    from rpr_sim.tools.runner import find_executable

    path = scenario(tmp_path, sensors)
    out = subprocess.run([find_executable("rpr-run"), str(path), "--dry-run"], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and f"key '{key}'" in lines[0] and str(path) in lines[0], out.stderr
    assert not (tmp_path / "runs").exists(), "nothing written"
