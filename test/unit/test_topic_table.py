"""The topic table: rpr_interfaces.topics names only known roles and conditions, and the table in
docs/architecture.md lists each topic, in the same order, with the same type, publisher and subscriber
roles (a conditional role with its condition in parentheses)."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

from rpr_interfaces import topics as T

REPO = Path(__file__).resolve().parents[2]
ARCHITECTURE = REPO / "docs" / "architecture.md"
NOT_NODES = {"rpr-run", "viewers"}  # readers the docs name that are no node of the graph
PROTOCOL = {T.READY, T.STATUS}  # rows of the docs that are the readiness protocol's, not TOPICS'


def table_errors(topics: dict[str, T.Topic]) -> list[str]:
    """What in a topic table names an unknown role or condition."""
    errors = []
    for t in topics.values():
        if t.publisher not in T.ROLES and t.publisher != "bag":
            errors.append(f"{t.name}: unknown publisher role {t.publisher!r}")
        if t.when not in T.CONDITIONS:
            errors.append(f"{t.name}: unknown condition {t.when!r}")
        for s in t.subscribers:
            if s.role not in T.ROLES:
                errors.append(f"{t.name}: unknown subscriber role {s.role!r}")
            if s.when not in T.CONDITIONS:
                errors.append(f"{t.name}: unknown condition {s.when!r} for {s.role}")
        if t.publisher == "bag" and t.subscribers:
            errors.append(f"{t.name}: not on the graph, yet subscribed")
    return errors


def test_the_table_names_known_roles_and_conditions():
    assert table_errors(T.TOPICS) == []
    assert set(T.ROLES.values()) <= set(T.CONDITIONS)
    bad = {"/x": replace(T.TOPICS[T.EE_TWIST], name="/x", subscribers=(T.Subscriber("enviroment", "contact"),))}
    assert table_errors(bad) == ["/x: unknown subscriber role 'enviroment'",
                                 "/x: unknown condition 'contact' for enviroment"]


def split_top(cell: str) -> list[str]:
    """A cell's comma-separated items, commas inside parentheses kept."""
    items, depth, cur = [], 0, ""
    for ch in cell:
        depth += (ch == "(") - (ch == ")")
        if ch == "," and depth == 0:
            items.append(cur.strip())
            cur = ""
        else:
            cur += ch
    return [*items, cur.strip()] if cur.strip() else items


def role_item(item: str) -> tuple[str, bool]:
    """'controller (when ...)' -> ('controller', True): the role, and whether a condition is given."""
    m = re.fullmatch(r"([a-z][a-z_-]*)(?::[^()]*)?\s*(\(.*\))?", item.strip())
    assert m, f"cannot read {item!r}"
    return m.group(1), m.group(2) is not None


def docs_rows(text: str) -> list[tuple[list[str], str, str, str]]:
    """(topics, type, publisher cell, subscribers cell) of each row of the Topics table."""
    section = text.split("\n## Topics\n", 1)[1].split("\n## ", 1)[0]
    rows = []
    for line in section.splitlines():
        if line.startswith("| `/"):
            cells = [c.strip() for c in line.strip("|").split(" | ")]
            rows.append((re.findall(r"`(/[^`]+)`", cells[0]), cells[1], cells[2], cells[3]))
    return rows


def docs_errors(text: str) -> list[str]:
    """Where the docs' topic table disagrees with rpr_interfaces.topics.TOPICS."""
    errors, order = [], []
    for names, type_cell, pub_cell, sub_cell in docs_rows(text):
        for name in names:
            if name in PROTOCOL:
                continue
            if name not in T.TOPICS:
                errors.append(f"{name}: in the docs, not in TOPICS")
                continue
            order.append(name)
            t = T.TOPICS[name]
            if type_cell != t.type.replace("/msg/", "/"):
                errors.append(f"{name}: type {type_cell!r}, TOPICS says {t.type!r}")
            role, conditional = role_item(pub_cell)
            if role != t.publisher:
                errors.append(f"{name}: publisher {role!r}, TOPICS says {t.publisher!r}")
            if conditional != (t.when != T.ALWAYS):
                errors.append(f"{name}: the publisher's condition ({t.when}) is "
                              f"{'not ' if not conditional else ''}in parentheses")
            items = dict(role_item(i) for i in split_top(sub_cell))
            items.pop("none", None)
            roles = {r: c for r, c in items.items() if r not in NOT_NODES}
            want = {s.role: s.when for s in t.subscribers}
            if set(roles) != set(want):
                errors.append(f"{name}: subscribers {sorted(roles)}, TOPICS says {sorted(want)}")
            for r, when in want.items():
                if when != T.ALWAYS and not roles.get(r, True):
                    errors.append(f"{name}: {r} subscribes when {when!r}, the docs give no condition")
    missing = [n for n in T.TOPICS if n not in order]
    if missing:
        errors.append(f"not in the docs: {', '.join(missing)}")
    elif order != list(T.TOPICS):
        errors.append(f"the docs' order {order} is not TOPICS' {list(T.TOPICS)}")
    return errors


def test_the_docs_table_agrees_with_topics_py():
    assert docs_errors(ARCHITECTURE.read_text(encoding="utf-8")) == []


def test_a_docs_table_that_disagrees_is_found():
    text = ARCHITECTURE.read_text(encoding="utf-8")
    twist = next(line for line in text.splitlines() if line.startswith("| `/ee_twist`"))
    pose = next(line for line in text.splitlines() if line.startswith("| `/ee_pose`"))
    wrench = next(line for line in text.splitlines() if line.startswith("| `/ee_wrench`"))
    cases = {
        twist.replace("environment (with a contact model, not in free space), recorder", "environment, recorder"):
            "/ee_twist: environment subscribes when 'contact model', the docs give no condition",
        twist.replace(", recorder |", " |"): "/ee_twist: subscribers ['environment'], TOPICS says "
                                            "['environment', 'recorder']",
        twist.replace("| plant |", "| environment |"): "/ee_twist: publisher 'environment', TOPICS says 'plant'",
        twist.replace("TwistStamped", "Twist"): "/ee_twist: type 'geometry_msgs/Twist', TOPICS says "
                                                "'geometry_msgs/msg/TwistStamped'",
        "": "not in the docs: /ee_twist",
    }
    for new, error in cases.items():
        assert error in docs_errors(text.replace(twist, new)), error
    swapped = text.replace(pose, "@@").replace(wrench, pose).replace("@@", wrench)
    assert any("order" in e for e in docs_errors(swapped))
