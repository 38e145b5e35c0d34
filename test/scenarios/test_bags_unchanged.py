"""A refactor keeps the behaviour: the in-process bags of a few report scenarios hold the same messages
as at the commit before the layers moved (golden_bags.json): the same topics and types, and every message
with the same log time, publish time and serialised bytes; and the files are byte-identical.

The laws' small solves and inverses go through OpenBLAS, which picks its kernels by CPU when numpy
loads, and other kernels give other bytes: the same commit gave the SkylakeX bags on the machine of
2026-12-19 and the Haswell ones on that of 2026-12-24. So each bag is recorded here by ``rpr-run
<scenario> --in-process`` with ``OPENBLAS_CORETYPE`` set, once per kernel of golden_bags.json (SkylakeX
needs AVX-512), and compared with that kernel's digests.

The digest reads the bag with mcap's own reader, not the project's. Re-record golden_bags.json only for
a change that is meant to change the bags, and say why in its commit; the file digest alone may be
re-recorded if the MCAP writer itself is replaced (the message digest must then still match)."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

KERNELS = json.loads((Path(__file__).with_name("golden_bags.json")).read_text())["kernels"]
#: the CPU flags an OpenBLAS kernel needs beyond those of Haswell (AVX2, FMA), which a kernel set on a CPU
#: without them would crash on
NEEDS = {"SkylakeX": ("avx512f", "avx512dq", "avx512bw", "avx512vl")}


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


def cpu_flags() -> set[str]:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("flags"):
            return set(line.split(":", 1)[1].split())
    return set()


@pytest.mark.parametrize("kernel", sorted(KERNELS))
@pytest.mark.parametrize("name", sorted(KERNELS["Haswell"]["scenarios"]))
def test_the_bag_is_the_one_recorded_before_the_refactor(name, kernel, tmp_path):
    missing = sorted(set(NEEDS.get(kernel, ())) - cpu_flags())
    if missing:
        pytest.skip(f"OpenBLAS's {kernel} kernels need {', '.join(missing)}, which this CPU does not have")
    run = subprocess.run([str(Path(sys.executable).with_name("rpr-run")), name, "--in-process", "--no-figures",
                          "--out", str(tmp_path)], env={**os.environ, "OPENBLAS_CORETYPE": kernel},
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    got = digest(tmp_path / "bag")
    want = KERNELS[kernel]["scenarios"][name]
    assert got["counts"] == want["counts"]
    assert got["messages"] == want["messages"], f"{name}, {kernel}: a message differs from the recorded bag"
    assert got["file"] == want["file"], f"{name}, {kernel}: the messages match but the MCAP file differs"


def test_both_kernels_hold_the_same_scenarios_and_counts():
    """The kernels change a few last bits of the floats, never what is recorded."""
    a, b = (KERNELS[k]["scenarios"] for k in ("Haswell", "SkylakeX"))
    assert a.keys() == b.keys() and all(a[n]["counts"] == b[n]["counts"] for n in a)
