"""experiments/storage_hall.py writes the committed storage-hall world (maps/storage_hall.yaml) from its seed,
and the world loads: walls, pillars and the crate stacks on their rows, each present for part of the day."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _module():
    spec = importlib.util.spec_from_file_location("storage_hall", ROOT / "experiments" / "storage_hall.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_committed_hall_is_the_generator_s_default(tmp_path):
    mod = _module()
    out = tmp_path / "hall.yaml"
    assert mod.main(["--out", str(out)]) == 0
    assert out.read_text() == (ROOT / "maps" / "storage_hall.yaml").read_text()
    assert mod.main(["--fill", "0.9", "--permanent", "0.1", "--out", str(out)]) == 0
    assert out.read_text() == (ROOT / "maps" / "storage_hall_busy.yaml").read_text()
    assert mod.world(4) != mod.world(3)


def test_the_hall_loads_as_a_world():
    from dyngrid.sim.world import load_world

    mod = _module()
    w = load_world(ROOT / "maps" / "storage_hall.yaml")
    crates = [o for o in w.semi_static if o.name.startswith("crate-")]
    assert len(crates) == 200  # 9 rows of 34 slots, each taken with probability 0.7 (seed 3)
    assert len(w.sessions) == len(mod.SESSIONS)
    starts = [s.start for s in w.sessions]
    present = [sum(o.present_at(t) for o in crates) for t in starts]
    assert min(present) >= 70 and max(present) <= 200  # the stacks there all day, and more during the day
    assert len(set(present)) > 1  # the hall changes between sessions
