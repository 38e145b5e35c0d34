"""Private rclpy and mcap_ros2 attributes live behind rpr_interfaces.shim alone, which checks the versions
it was written for and fails with one clear line otherwise."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import pytest

from rpr_interfaces import shim

REPO = Path(__file__).resolve().parents[2]
PRIVATE = re.compile(r"\._time_source\b|\._parameter_overrides\b|\._clock_sub\b|\.publish_raw\b|"
                     r"mcap_ros2\._dynamic|\._channel_ids\b|\brcl_time_point_t\b|set_ros_time_override")


def test_no_module_but_the_shim_touches_a_private_attribute():
    hits = []
    for root in ("rpr_interfaces", "rpr_sim", "rpr_controllers", "bench"):
        for path in sorted((REPO / root).rglob("*.py")):
            if path == REPO / "rpr_interfaces" / "shim.py":
                continue
            for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                code = line.split("#", 1)[0]
                if PRIVATE.search(code) and not code.strip().startswith(('"', "'")):
                    hits.append(f"{path.relative_to(REPO)}:{i}: {line.strip()}")
    assert not hits, "\n".join(hits)


def test_the_private_pattern_finds_a_use():
    assert PRIVATE.search("names = node._parameter_overrides")
    assert PRIVATE.search("from mcap_ros2._dynamic import serialize_dynamic")
    assert not PRIVATE.search("node.get_parameter('x')")


def test_the_installed_versions_are_the_ones_written_for():
    shim.check.cache_clear()
    for package in shim.WRITTEN_FOR:
        assert shim.check(package) in shim.WRITTEN_FOR[package]


def test_another_version_is_refused_naming_both_and_the_remedy(monkeypatch):
    shim.check.cache_clear()
    monkeypatch.setattr(shim, "installed_version", lambda package: "99.0.0")
    with pytest.raises(shim.UnsupportedVersion) as err:
        shim.check("rclpy")
    text = str(err.value)
    assert "99.0.0" in text and "7.1.6" in text and "requirements.txt" in text and "\n" not in text
    with pytest.raises(shim.UnsupportedVersion):
        shim.raw_publisher(SimpleNamespace(handle=SimpleNamespace(publish_raw=print)))
    shim.check.cache_clear()


def test_a_missing_attribute_is_refused_naming_it():
    shim.check.cache_clear()
    with pytest.raises(shim.UnsupportedVersion, match="_parameter_overrides"):
        shim.parameter_overrides(SimpleNamespace())
    with pytest.raises(shim.UnsupportedVersion, match="publish_raw"):
        shim.raw_publisher(SimpleNamespace(handle=SimpleNamespace()))


def test_the_dynamic_encoder_comes_through_the_shim():
    generate, serialize = shim.mcap_dynamic()
    enc = serialize("std_msgs/msg/String", "string data")["std_msgs/msg/String"]
    dec = generate("std_msgs/msg/String", "string data")["std_msgs/msg/String"]
    assert dec(enc({"data": "hi"})).data == "hi"


def test_the_installed_version_from_the_dist_info_is_importlib_metadatas():
    from importlib import metadata

    assert shim.installed_version("rclpy") == metadata.version("ros-jazzy-rclpy")
    assert shim.installed_version("mcap_ros2") == metadata.version("mcap-ros2-support")


def test_without_a_dist_info_beside_the_package_importlib_metadata_answers(monkeypatch, tmp_path):
    import importlib.machinery
    import importlib.util
    from importlib import metadata

    fake = tmp_path / "site" / "rclpy" / "__init__.py"
    fake.parent.mkdir(parents=True)
    fake.write_text("")
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: importlib.machinery.ModuleSpec(name, None,
                                                                                                origin=str(fake)))
    assert shim.installed_version("rclpy") == metadata.version("ros-jazzy-rclpy")
