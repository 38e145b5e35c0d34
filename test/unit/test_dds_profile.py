"""Who can reach a run: the nodes' environment (rpr_sim.tools.runner.child_env, the loopback-only profile
of rpr_sim.model.config.dds_environment) and the profile itself. test/nodes/test_outside_host.py runs it."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

from rpr_sim.model.config import (
    DDS_PROFILES_ENV,
    LOCALHOST_PROFILE,
    MULTI_HOST_ENV,
    ConfigError,
    config_dir,
    dds_environment,
    multi_host,
)
from rpr_sim.tools.runner import child_env, main

NS = {"d": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def test_a_run_s_nodes_get_the_loopback_profile_and_localhost_discovery(monkeypatch):
    monkeypatch.setenv(MULTI_HOST_ENV, "1")  # rpr-run's own environment does not open the run
    env = child_env(17)
    assert env[DDS_PROFILES_ENV] == str(config_dir() / LOCALHOST_PROFILE)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and env["ROS_DOMAIN_ID"] == "17"
    assert MULTI_HOST_ENV not in env


def test_multi_host_drops_the_loopback_profile_and_discovers_on_the_subnet(monkeypatch):
    monkeypatch.setenv(DDS_PROFILES_ENV, str(config_dir() / LOCALHOST_PROFILE))  # left by a one-host run
    env = child_env(17, multi_host=True)
    assert DDS_PROFILES_ENV not in env
    assert env[MULTI_HOST_ENV] == "1" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    monkeypatch.setenv(DDS_PROFILES_ENV, "/etc/my_profile.xml")  # a user's own profile stays
    assert child_env(17, multi_host=True)[DDS_PROFILES_ENV] == "/etc/my_profile.xml"


@pytest.mark.parametrize(("value", "expected"), [("", False), ("0", False), ("1", True)])
def test_rpr_arm_multi_host(value, expected):
    assert multi_host({MULTI_HOST_ENV: value}) is expected
    assert dds_environment(expected) == ({} if expected else {DDS_PROFILES_ENV: str(config_dir() / LOCALHOST_PROFILE)})


def test_a_bad_rpr_arm_multi_host_is_one_error_naming_the_key():
    with pytest.raises(ConfigError, match=f"key '{MULTI_HOST_ENV}'.*got 'yes'"):
        multi_host({MULTI_HOST_ENV: "yes"})


def test_the_profile_binds_udp_to_loopback_and_replaces_the_builtin_transports():
    root = ET.parse(config_dir() / LOCALHOST_PROFILE).getroot()
    kinds = {t.find("d:transport_id", NS).text: t.find("d:type", NS).text
             for t in root.iterfind(".//d:transport_descriptor", NS)}
    assert sorted(kinds.values()) == ["SHM", "UDPv4"]
    udp = next(t for t in root.iterfind(".//d:transport_descriptor", NS) if t.find("d:type", NS).text == "UDPv4")
    assert [i.get("name") for i in udp.iterfind("d:interfaces/d:allowlist/d:interface", NS)] == ["127.0.0.1"]
    participant = root.find(".//d:participant", NS)
    assert participant.get("is_default_profile") == "true"
    assert participant.find("d:rtps/d:useBuiltinTransports", NS).text == "false"
    assert sorted(t.text for t in participant.iterfind("d:rtps/d:userTransports/d:transport_id", NS)) == sorted(kinds)


@pytest.mark.parametrize("other", ["--in-process", "--dry-run", "--all"])
def test_multi_host_opens_a_graph_run_only(other, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["demo", "--multi-host", other] if other != "--all" else ["--all", "--multi-host"])
    assert exc.value.code == 2
    assert "--multi-host" in capsys.readouterr().err
