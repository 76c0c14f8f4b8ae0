"""The README for users: within 250 lines, and its Python API example runs as written.

The example's ``python`` block is a doctest: it simulates a short day with the built-in parking lot (so it
needs no data outside the repository), learns a dynamic grid, localizes a session with RBPF-HMM and reads the
estimate and the up-to-date map; every printed value must match.
"""

from __future__ import annotations

import doctest
import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks(text: str) -> list[str]:
    """The contents of every fenced ```python block."""
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_readme_is_short():
    assert len(README.read_text(encoding="utf-8").splitlines()) <= 250


def test_readme_api_example_runs(tmp_path, monkeypatch):
    blocks = python_blocks(README.read_text(encoding="utf-8"))
    assert len(blocks) == 1 and blocks[0].count(">>>") >= 10
    monkeypatch.chdir(tmp_path)  # the example writes its simulated day into ./day
    test = doctest.DocTestParser().get_doctest(blocks[0], {}, "README.md", str(README), 0)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    out: list[str] = []
    runner.run(test, out=out.append)
    assert runner.failures == 0, "".join(out)
    assert (tmp_path / "day" / "manifest.json").exists()


def test_the_checker_sees_a_wrong_line(tmp_path):
    """A block whose printed value is wrong fails: the runner above is not a test that cannot fail."""
    block = ">>> 1 + 1\n3\n"
    test = doctest.DocTestParser().get_doctest(block, {}, "x", "x", 0)
    runner = doctest.DocTestRunner()
    runner.run(test, out=lambda s: None)
    assert runner.failures == 1
    assert python_blocks("text\n```python\n>>> 2\n2\n```\n") == [">>> 2\n2\n"]
