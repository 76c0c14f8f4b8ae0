"""The package's import-time set-up: numba's kernel cache keyed on every dyngrid source."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROBE = "import os, sys, dyngrid; print(os.environ.get('NUMBA_CACHE_DIR', '')); print('numba' in sys.modules)"


def _run(env_extra, drop=("NUMBA_CACHE_DIR",)):
    env = {k: v for k, v in os.environ.items() if k not in drop}
    env.update(env_extra)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True,
                         cwd=ROOT)
    return out.stdout.split("\n")


def test_cache_dir_named_after_the_sources(tmp_path):
    first = _run({"XDG_CACHE_HOME": str(tmp_path)})
    again = _run({"XDG_CACHE_HOME": str(tmp_path)})
    d = Path(first[0])
    assert d.parent == tmp_path / "dyngrid" / "numba" and d.is_dir()
    assert len(d.name) == 16 and again[0] == first[0]  # the same sources, the same cache
    assert first[1] == "False"  # importing dyngrid does not import numba


def test_cache_dir_changes_when_a_source_changes(tmp_path):
    """A copy of the package whose one file is edited gets another cache directory."""
    import shutil

    pkg = tmp_path / "src"
    shutil.copytree(ROOT / "dyngrid", pkg / "dyngrid", ignore=shutil.ignore_patterns("__pycache__"))
    env = {"XDG_CACHE_HOME": str(tmp_path / "cache")}
    env_pp = dict(os.environ)
    env_pp.pop("NUMBA_CACHE_DIR", None)
    env_pp.update(env, PYTHONPATH=str(pkg))

    def probe():
        return subprocess.run([sys.executable, "-c", PROBE], env=env_pp, capture_output=True, text=True, cwd=tmp_path,
                              check=True).stdout.split("\n")[0]

    before = probe()
    f = pkg / "dyngrid" / "grid" / "raycast.py"
    f.write_text(f.read_text() + "\n# edited\n")
    after = probe()
    assert before != after and Path(after).is_dir()


def test_numba_cache_dir_from_the_environment_wins(tmp_path):
    out = _run({"NUMBA_CACHE_DIR": str(tmp_path / "mine"), "XDG_CACHE_HOME": str(tmp_path)}, drop=())
    assert out[0] == str(tmp_path / "mine")
