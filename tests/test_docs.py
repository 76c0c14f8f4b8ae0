"""The user documentation hangs together: every relative link in README.md, docs/*.md and
experiments/README.md names a file of the repository (and, with ``#anchor``, a heading in it), and no
document or docstring sends the reader to a file outside the repository."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", REPO / "experiments" / "README.md", *sorted((REPO / "docs").glob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces to hyphens."""
    h = heading.strip().lower()
    h = re.sub(r"[^\w\- ]", "", h)
    return h.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    text = re.sub(r"^```.*?^```", "", path.read_text(encoding="utf-8"), flags=re.S | re.M)
    return {anchor(m.group(1)) for m in re.finditer(r"^#+\s+(.*)$", text, flags=re.M)}


def broken_links(path: Path, root: Path = REPO) -> list[str]:
    bad = []
    for target in LINK.findall(path.read_text(encoding="utf-8")):
        if re.match(r"[a-z]+://", target) or target.startswith("mailto:"):
            continue
        file, _, frag = target.partition("#")
        dest = (path.parent / file).resolve() if file else path
        if not dest.exists() or root not in dest.parents:
            bad.append(f"{path.name}: {target} (no such file in the repository)")
        elif frag and dest.suffix == ".md" and frag not in anchors(dest):
            bad.append(f"{path.name}: {target} (no heading #{frag})")
    return bad


@pytest.mark.parametrize("path", DOCS, ids=lambda p: str(p.relative_to(REPO)))
def test_links_resolve(path):
    assert broken_links(path) == []


def test_nothing_points_outside_the_repository():
    """Docstrings cite docs/algorithms.md, not a design note; documents name no shared design or seed file."""
    bad = [str(p.relative_to(REPO)) for p in (REPO / "dyngrid").rglob("*.py")
           if re.search(r"(?<!docs/)algorithms\.md|design notes", p.read_text(encoding="utf-8"), flags=re.I)]
    bad += [str(p.relative_to(REPO)) for p in DOCS
            if re.search(r"shared/design|shared/seeds|design/algorithms", p.read_text(encoding="utf-8"))]
    assert bad == []


def test_the_checker_finds_a_broken_link_and_anchor(tmp_path):
    (tmp_path / "a.md").write_text("# Title (Sec. 6.1)\n\nsee [b](b.md) and [t](#title-sec-61) [x](#nope)\n")
    assert anchor("Memory (Sec. 6.2)") == "memory-sec-62"
    bad = broken_links(tmp_path / "a.md", root=tmp_path)
    assert len(bad) == 2 and "b.md" in bad[0] and "#nope" in bad[1]
