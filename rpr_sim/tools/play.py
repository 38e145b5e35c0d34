"""rpr-play: publish a bag's topics onto the graph, as ``ros2 bag play`` does (rosbag2 is not among the wheels).

    rpr-play runs/demo/bag                          # every topic, at the recorded times
    rpr-play runs/demo/bag --rate 0 --topics /joint_states /ee_pose
    rpr-play runs/demo/bag --clock --loop           # /clock from the recorded times, until Ctrl-C

Any rosbag2 MCAP bag plays (the project's, or one written by rosbags or rosbag2). Messages go out in
recorded (log-time) order, at their recorded times scaled by ``--rate`` (0: as fast as possible), byte
for byte as recorded, on the ROS_DOMAIN_ID of the environment. Each topic is published with the QoS the
bag's metadata recorded for it (reliability, durability, depth; transient local for the latched ones,
``/robot_description`` and ``/environment/markers``, so a subscriber that joins later still gets them). Before
the first message it waits, up to ``--wait`` seconds, for every played topic to have a subscriber; at
the end, up to ``--wait`` seconds, for every reliable subscriber to acknowledge everything, so a
subscriber that was there gets every message.

A topic whose message type is not installed (``/tf``, ``/tf_static``: tf2_msgs is not among the PyPI
wheels) is not played, and said so; naming one in ``--topics`` is an error. ``/parameter_events`` and
``/rosout`` are played only when named in ``--topics``: replaying another run's parameter events onto a
live graph would look like changes of its nodes. With ``--clock`` the bag's own ``/clock`` is not
played: the player publishes ``/clock`` = each message's recorded time before it.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from rpr_interfaces import topics as T
from rpr_sim.model.config import ConfigError
from rpr_sim.tools.cli import parser, run_cli

PROG = "rpr-play"
#: ROS's own topics: played only when named
NOT_BY_DEFAULT = (T.PARAMETER_EVENTS, "/rosout")

EPILOG = """ros2 bag play's options and rpr-play's:
  ros2 bag play                    rpr-play
  <bag>                            <bag> (a directory, or its .mcap file)
  -r/--rate R                      --rate R (0 here: as fast as possible)
  --topics T [T ...]               --topics T [T ...]
  -l/--loop                        --loop
  --clock [HZ]                     --clock (one /clock at each recorded time, not at a fixed rate)
  --wait-for-all-acked MS          always, up to --wait s at the end
  (none)                           --wait S: first, each played topic has a subscriber (5 s)
  --qos-profile-overrides-path, --remap, --start-offset, --delay, --start-paused, keyboard controls:
                                   not supported

examples:
  rpr-run demo --out runs/demo && rpr-play runs/demo/bag --rate 2
  rpr-play runs/demo/bag --rate 0 --topics /joint_states /robot_description --wait 10
  rpr-play runs/demo/bag --clock --loop          # on the ROS_DOMAIN_ID of the environment, until Ctrl-C

exit codes: 0 played, 1 failed, 2 bad input (no bag, a truncated or empty one, an unknown topic or one
whose type is not installed), 130/143 interrupted (--loop runs until then)
"""


def recorded_qos(bag: Path) -> dict[str, dict[str, Any]]:
    """topic -> its first offered QoS profile in metadata.yaml (a list, or the YAML text older rosbag2
    versions write); {} without metadata.yaml."""
    from rpr_interfaces.bag import bag_info

    if not (bag / "metadata.yaml").is_file():
        return {}
    out = {}
    for entry in bag_info(bag).get("topics_with_message_count", []):
        meta = entry.get("topic_metadata", {})
        profiles = meta.get("offered_qos_profiles") or []
        if isinstance(profiles, str):
            profiles = yaml.safe_load(profiles) or []
        if isinstance(profiles, list) and profiles and isinstance(profiles[0], dict):
            out[str(meta.get("name"))] = profiles[0]
    return out


def read_messages(bag: Path) -> tuple[list[tuple[int, str, bytes]], dict[str, str]]:
    """Every message (log time, topic, bytes) in log-time order, and topic -> type."""
    from mcap.reader import make_reader

    from rpr_interfaces import wire as W
    from rpr_sim.tools.replay import check_bag

    files = check_bag(bag)
    messages: list[tuple[int, str, bytes]] = []
    types: dict[str, str] = {}
    try:
        for f in files:
            with open(f, "rb") as fh:
                for schema, channel, message in make_reader(fh).iter_messages(log_time_order=True):
                    types.setdefault(channel.topic, W.normalize_type(schema.name) if schema else "")
                    messages.append((message.log_time, channel.topic, bytes(message.data)))
    except Exception as exc:  # mcap's own errors on a damaged file
        raise ConfigError(f"bag {bag}: cannot read it ({type(exc).__name__}: {exc}); if its recorder was "
                          f"killed, recover it first: rpr-bag-recover {bag} --out {bag}_recovered") from None
    if not messages:
        raise ConfigError(f"bag {bag} is empty: it holds no message")
    messages.sort(key=lambda m: m[0])  # stable: the file's order within one time
    return messages, types


def choose_topics(types: dict[str, str], wanted: Sequence[str] | None, clock: bool) -> tuple[list[str], list[str]]:
    """(topics to play, topics left out with the reason); an unknown or uninstalled named topic: ConfigError."""
    from rpr_sim.nodes.player import message_class

    played, skipped = [], []
    for topic in wanted or types:
        if topic not in types:
            raise ConfigError(f"--topics: the bag has no topic {topic} (it has {', '.join(sorted(types))})")
        if clock and topic == T.CLOCK:
            skipped.append(f"{topic} (--clock publishes it)")
            continue
        if wanted is None and topic in NOT_BY_DEFAULT:
            skipped.append(f"{topic} (name it in --topics to play it)")
            continue
        try:
            message_class(types[topic])
        except (ImportError, AttributeError, ValueError):
            if wanted is not None:
                raise ConfigError(f"--topics: {topic} is {types[topic]}, which is not installed") from None
            skipped.append(f"{topic} ({types[topic]} is not installed)")
            continue
        played.append(topic)
    if not played:
        raise ConfigError("no topic to play" + (f" (left out: {'; '.join(skipped)})" if skipped else ""))
    return played, skipped


def _main(argv: Sequence[str] | None) -> int:
    doc = __doc__.split("\n\n", 2)
    p = parser(PROG, doc[0].strip() + "\n\n" + doc[2].strip(), EPILOG)
    p.add_argument("bag", help="a rosbag2 MCAP bag directory (or its .mcap file)")
    p.add_argument("-r", "--rate", type=float, default=1.0, help="play at R times the recorded speed; 0: as fast "
                   "as possible (default 1)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics (default: every topic "
                   "whose type is installed, but /parameter_events and /rosout)")
    p.add_argument("-l", "--loop", action="store_true", help="play again and again, until SIGINT or SIGTERM")
    p.add_argument("--clock", action="store_true", help="publish /clock with each message's recorded time")
    p.add_argument("--wait", type=float, default=5.0, metavar="S", help="wait up to S s for each played topic "
                   "to have a subscriber before the first message, and for every reliable subscriber to "
                   "acknowledge everything at the end (default 5)")
    args = p.parse_args(argv)
    if args.rate < 0:
        raise ConfigError(f"--rate: expected 0 (as fast as possible) or more, got {args.rate:g}")
    if args.wait < 0:
        raise ConfigError(f"--wait: expected 0 or more seconds, got {args.wait:g}")
    bag = Path(args.bag)
    messages, types = read_messages(bag)
    played, skipped = choose_topics(types, args.topics, args.clock)
    if skipped:
        print(f"{PROG}: not played: {'; '.join(skipped)}", file=sys.stderr)
    qos = recorded_qos(bag if bag.is_dir() else bag.parent)
    chosen = set(played)
    messages = [m for m in messages if m[1] in chosen]
    counts = {t: 0 for t in played}
    for _t, topic, _d in messages:
        counts[topic] += 1

    import os

    from rpr_sim.model.config import dds_environment, multi_host

    os.environ.update(dds_environment(multi_host()))  # the graph's transport, as every rpr_arm node
    from rpr_sim.nodes.player import BagPlayer, qos_profile

    player = BagPlayer({t: (types[t], qos_profile(qos.get(t), counts[t], t in T.LATCHED_TOPICS)) for t in played},
                       clock=args.clock)
    try:
        missing = player.wait_for_subscribers(args.wait)
        if missing:
            print(f"{PROG}: no subscriber after {args.wait:g} s on {', '.join(missing)}: playing anyway",
                  file=sys.stderr)
        print(f"{PROG}: playing {len(messages)} messages on {len(played)} topics", flush=True)
        loops = 0
        started = time.monotonic()
        while True:
            player.play(messages, args.rate)
            loops += 1
            if not args.loop:
                break
            print(f"{PROG}: loop {loops} played", flush=True)
        played_s = time.monotonic() - started  # the first message to the last, without the acknowledgements
        unacked = player.wait_for_acks(max(args.wait, 0.1))
        if unacked:
            print(f"{PROG}: not acknowledged by every subscriber within {args.wait:g} s: {', '.join(unacked)}",
                  file=sys.stderr)
        recorded_s = (messages[-1][0] - messages[0][0]) / 1e9 if messages else 0.0
        print(f"{PROG}: played {len(messages) * loops} messages on {len(played)} topics"
              + (f" ({loops} loops)" if loops > 1 else "")
              + f" in {played_s:.3f} s (recorded: {recorded_s * loops:.3f} s, rate {args.rate:g})")
    finally:
        player.close()
    return 0


def main(argv: Sequence[str] | None = None) -> None:
    sys.exit(run_cli(PROG, _main, argv))


if __name__ == "__main__":
    main()
