"""A refactor keeps the behaviour: the in-process bags of a few report scenarios hold the same messages
as at the commit before the layers moved (golden_bags.json): the same topics and types, and every message
with the same log time, publish time and serialised bytes; and the files are byte-identical.

The digest reads the bag with mcap's own reader, not the project's. Re-record golden_bags.json only for
a change that is meant to change the bags, and say why in its commit; the file digest alone may be
re-recorded if the MCAP writer itself is replaced (the message digest must then still match)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
from mcap.reader import make_reader

GOLDEN = json.loads((Path(__file__).with_name("golden_bags.json")).read_text())["scenarios"]


def digest(bag: Path) -> dict:
    files = sorted(Path(bag).glob("*.mcap"))
    h = hashlib.sha256()
    counts: dict[str, int] = {}
    for f in files:
        with open(f, "rb") as fh:
            for schema, channel, msg in make_reader(fh).iter_messages(log_time_order=True):
                name = schema.name if schema else ""
                payload = hashlib.sha256(msg.data).hexdigest()
                h.update(f"{channel.topic}|{name}|{msg.log_time}|{msg.publish_time}|{payload}\n".encode())
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return {"messages": h.hexdigest(), "file": hashlib.sha256(b"".join(f.read_bytes() for f in files)).hexdigest(),
            "counts": counts}


def _tiny_bag(folder: Path, payload: bytes, log_time: int = 1) -> Path:
    from mcap.writer import Writer

    folder.mkdir()
    with open(folder / "bag_0.mcap", "wb") as fh:
        w = Writer(fh)
        w.start("ros2", "test")
        sid = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        cid = w.register_channel("/chatter", "cdr", sid)
        w.add_message(cid, log_time=log_time, data=payload, publish_time=log_time)
        w.finish()
    return folder


def test_the_digest_sees_one_changed_byte_and_one_changed_time(tmp_path):
    ref = digest(_tiny_bag(tmp_path / "a", b"\x00\x01\x00\x00hello"))
    assert digest(_tiny_bag(tmp_path / "b", b"\x00\x01\x00\x00hellp"))["messages"] != ref["messages"]
    assert digest(_tiny_bag(tmp_path / "c", b"\x00\x01\x00\x00hello", log_time=2))["messages"] != ref["messages"]
    assert digest(_tiny_bag(tmp_path / "d", b"\x00\x01\x00\x00hello")) == ref


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_the_bag_is_the_one_recorded_before_the_refactor(name, scenario_run):
    got = digest(scenario_run(name).bag)
    want = GOLDEN[name]
    assert got["counts"] == want["counts"]
    assert got["messages"] == want["messages"], f"{name}: a message differs from the recorded bag"
    assert got["file"] == want["file"], f"{name}: the messages match but the MCAP file differs"
