"""Bench section 8, play: how long `rpr-play` takes to play a bag at --rate 1, 2 and 0 (as fast as possible).

The bag is written here: /joint_states and /ee_pose at 1 kHz for ``seconds`` of recorded time. Each run is
`rpr-play <bag> --rate R --wait 0` on a domain of its own (nobody subscribes: the player's own pacing
is what is measured); its last line gives the time from its first message to its last. --rate 2 should
take half the recorded time: the target is that ratio within 10 %, which needs a quiet machine (a busy
one makes the player late on some messages, and it never plays faster to catch up beyond its schedule).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

RATES = (1.0, 2.0, 0.0)
_PLAYED = re.compile(r"played (\d+) messages .* in ([0-9.]+) s \(recorded: ([0-9.]+) s")


def make_bag(path: Path, seconds: float) -> int:
    from rpr_interfaces import topics as T
    from rpr_interfaces import wire as W
    from rpr_interfaces.bag import BagWriter

    names = ["joint1", "joint2", "joint3"]
    js, pose = W.JointStateBytes(names, 3, 3, 3), W.PoseBytes()
    steps = int(seconds * 1000) + 1
    with BagWriter(path) as bag:
        for topic in (T.JOINT_STATES, T.EE_POSE):
            bag.add_topic(topic, T.TOPICS[topic].type, T.offered_qos_yaml(T.DATA_QOS))
        for k in range(steps):
            t = k * 1_000_000
            q = np.array([0.001 * k, 0.0, 0.5])
            bag.write_step(t, [(T.JOINT_STATES, js(t, q, q, q)), (T.EE_POSE, pose(t, q, [0.0, 0.0, 0.0, 1.0]))])
    return 2 * steps


def run(work: Path, seconds: float = 4.0) -> dict[str, Any]:
    from rpr_sim.tools.domain import claim_domain
    from rpr_sim.tools.runner import child_env

    work.mkdir(parents=True, exist_ok=True)
    bag = work / "bag"
    messages = make_bag(bag, seconds)
    exe = str(Path(sys.executable).with_name("rpr-play"))
    out: dict[str, Any] = {"recorded_s": seconds, "messages": messages, "rates": {}}
    for rate in RATES:
        with claim_domain() as claim:
            env = {**child_env(claim.domain_id), "ROS_DOMAIN_ID": str(claim.domain_id)}
            p = subprocess.run([exe, str(bag), "--rate", f"{rate:g}", "--wait", "0"], capture_output=True, text=True,
                               env={**os.environ, **env}, timeout=120 + 2 * seconds)
        m = _PLAYED.search(p.stdout)
        out["rates"][f"{rate:g}"] = {"exit": p.returncode, "played_s": float(m.group(2)) if m else None,
                                     "stderr": p.stderr.strip()[-300:]}
    return out
