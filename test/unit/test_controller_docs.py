"""docs/controllers/*.md are what rpr_sim.tools.controller_docs writes (regenerated in memory), their links resolve,
and the check can fail (a changed PARAMS default makes the page stale)."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from rpr_controllers.base import ControlLaw, load_law
from rpr_sim.tools import controller_docs as CD

SCHEMES = ["joint_pd_gravity", "joint_inverse_dynamics", "adaptive", "op_pd_gravity", "op_inverse_dynamics",
           "compliance", "force_control", "parallel_force_position", "admittance"]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


@pytest.fixture(scope="module")
def pages() -> dict[str, str]:
    return CD.generate()


def page(scheme: str) -> str:
    return (CD.DOCS_DIR / f"{scheme}.md").as_posix()


def test_pages_are_up_to_date(pages: dict[str, str]) -> None:
    stale = CD.stale_pages(pages)
    assert not stale, f"stale pages (run `make docs`): {', '.join(stale)}"


def test_every_scheme_has_a_page_in_report_order(pages: dict[str, str]) -> None:
    assert sorted(pages) == sorted([page(s) for s in SCHEMES] + [(CD.DOCS_DIR / CD.INDEX).as_posix()])
    index = pages[(CD.DOCS_DIR / CD.INDEX).as_posix()]
    assert [index.index(f"[{s}]({s}.md)") for s in SCHEMES] == sorted(index.index(f"[{s}]({s}.md)") for s in SCHEMES)


def test_generation_is_deterministic(pages: dict[str, str]) -> None:
    assert CD.generate() == pages


def test_a_changed_default_makes_the_check_fail(monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    law = load_law("joint_pd_gravity")
    changed = tuple(dataclasses.replace(s, default=51.0) if s.name == "KP" else s for s in law.PARAMS)
    monkeypatch.setattr(law, "PARAMS", changed)
    regenerated = CD.generate()
    assert "| `KP` | double[] | vector of nq (one per joint); 1 value = all | `[51.0]` |" \
        in regenerated[page("joint_pd_gravity")]
    assert CD.stale_pages(regenerated) == [page("joint_pd_gravity")]
    assert CD.main(["--check"]) == 1
    assert f"stale: {page('joint_pd_gravity')}" in capsys.readouterr().err


def test_links_are_relative_and_resolve(pages: dict[str, str]) -> None:
    for rel, text in pages.items():
        here = (CD.ROOT / rel).parent
        prose = re.sub(r"`[^`\n]*`", "", re.sub(r"```.*?```", "", text, flags=re.S))  # not in code
        for target in LINK.findall(prose):
            assert not re.match(r"[a-z]+:", target) and not target.startswith("/"), f"{rel}: {target} not relative"
            path, _, anchor = target.partition("#")
            dest = (here / path).resolve() if path else CD.ROOT / rel
            assert dest.exists(), f"{rel}: link {target} points nowhere"
            if anchor:
                dest_rel = dest.relative_to(CD.ROOT).as_posix()
                headings = re.findall(r"^#+ (.+)$", pages.get(dest_rel) or dest.read_text(), re.M)
                slugs = {re.sub(r"[^\w\- ]", "", h.lower()).replace(" ", "-") for h in headings}
                assert anchor in slugs, f"{rel}: no heading #{anchor} in {dest_rel}"


def test_page_content(pages: dict[str, str]) -> None:
    text = pages[page("force_control")]
    assert "ros2 run rpr_arm force_control" in text
    assert "τ = B(q) y + n(q, q̇) + Jᵀ(q) h_e" in text  # the equation block of the docstring
    for topic in ("/joint_states", "/force_reference", "/ee_wrench", "/effort_command"):
        assert f"`{topic}`" in text
    assert "/cartesian_reference" not in text  # force_control NEEDS no Cartesian reference
    assert "| `variant` | string | scalar | `PI` | one of: P, PI | yes |" in text
    assert "| `mode` | string | `lockstep` | one of: lockstep, realtime | no (fixed at start) |" in text
    assert "Report eq 3.1:" in pages[page("joint_pd_gravity")]


def test_write_and_orphans(tmp_path: Path, pages: dict[str, str]) -> None:
    (tmp_path / CD.SCENARIOS_DIR).mkdir(parents=True)
    docs = tmp_path / CD.DOCS_DIR
    docs.mkdir(parents=True)
    (docs / "gone.md").write_text(CD.MARKER + "\n# gone\n")  # generated once, no longer
    (docs / "notes.md").write_text("# hand-written\n")
    fresh = CD.generate(tmp_path)
    changed = CD.write_pages(fresh, tmp_path)
    assert (CD.DOCS_DIR / "gone.md").as_posix() in changed
    assert not (docs / "gone.md").exists() and (docs / "notes.md").exists()
    assert CD.stale_pages(fresh, tmp_path) == []
    assert "No scenario in config/scenarios runs this scheme." in fresh[page("admittance")]


def test_a_docstring_without_its_equation_is_refused() -> None:
    class NoEquation(ControlLaw):
        """A law (section 9.9, eq 9.9).

        Prose only, no indented equation.
        """

    with pytest.raises(CD.DocError, match="no equation"):
        CD.parse_law_doc("no_equation", NoEquation)
    doc = CD.parse_law_doc("joint_pd_gravity", load_law("joint_pd_gravity"))
    assert (doc.section, doc.equation_number) == ("3.1", "3.1")
    assert doc.equation.startswith("τ = g(q) + K_P q̃ − K_D q̇")
