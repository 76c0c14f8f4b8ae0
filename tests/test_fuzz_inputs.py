"""Fuzzing every reader and command front with mutations of tiny valid files (tests/data/robustness/room.*).

Allowed outcomes: a result, or a :class:`~dyngrid.errors.DyngridError` (for a command: exit status 1 with one
``dyngrid: error:`` line, or 0).  Anything else — a Python exception from inside dyngrid, a traceback, a
changed input file — fails.  Each test runs under an address-space limit (the process's size when the test
starts plus 2 GB), so an input that would blow up memory raises ``MemoryError`` and fails the test instead of
taking the machine down.

Two profiles: the default run draws a few examples per reader (the whole file in well under a minute); the
``slow`` variants (``make test-all``) draw hundreds.
"""

from __future__ import annotations

import contextlib
import io
import os
import resource
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dyngrid.cli.main import main
from dyngrid.errors import DyngridError
from dyngrid.limits import MAX_IMAGE_PIXELS

DATA = Path(__file__).parent / "data" / "robustness"
FAST, LONG = 12, 300
#: Tokens that broke readers before: empty fields, signs, non-finite and huge values, Python-only numbers.
NASTY = ["", "0", "-0", "-1", "1", "2", "nan", "NaN", "inf", "-inf", "1e308", "1e-320", "100000", "4294967296",
         "99999999999999999999", "1_0", "0x10", ".", "-", "1.5.2", "#", "FLASER", "ODOM", "PARAM", "\t", "é",
         "[", "]", "{", "}", ":", "- ", "~", "null", "true", "'", '"', "&a", "*a", "!!python/object"]


@contextlib.contextmanager
def memory_cap(extra_bytes: int = 2 * 1024 ** 3):
    """Limit this process's address space to its current size plus ``extra_bytes`` for the block."""
    with open("/proc/self/statm") as fh:
        vm = int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = vm + extra_bytes
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def _settings(n):
    return settings(max_examples=n, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


# ------------------------------------------------------------------------------------------- mutations
@st.composite
def text_mutation(draw, text: str):
    """``text`` with a few edits: a token replaced by a nasty one, a line duplicated or dropped, a cut."""
    lines = text.splitlines(keepends=True)
    for _ in range(draw(st.integers(1, 4))):
        if not lines:
            break
        op = draw(st.sampled_from(["token", "token", "token", "dup", "drop", "cut", "insert"]))
        i = draw(st.integers(0, len(lines) - 1))
        if op == "token":
            tok = lines[i].split(" ")
            j = draw(st.integers(0, len(tok) - 1))
            tok[j] = draw(st.sampled_from(NASTY)) + ("\n" if tok[j].endswith("\n") else "")
            lines[i] = " ".join(tok)
        elif op == "dup":
            lines.insert(i, lines[i])
        elif op == "drop":
            del lines[i]
        elif op == "insert":
            lines.insert(i, " ".join(draw(st.lists(st.sampled_from(NASTY), min_size=1, max_size=6))) + "\n")
        else:
            lines = lines[:i] + [lines[i][:draw(st.integers(0, len(lines[i])))]]
    return "".join(lines)


@st.composite
def byte_mutation(draw, data: bytes):
    """``data`` with bytes flipped, a range deleted or the end cut."""
    b = bytearray(data)
    for _ in range(draw(st.integers(1, 4))):
        if not b:
            break
        op = draw(st.sampled_from(["flip", "flip", "delete", "cut", "insert"]))
        i = draw(st.integers(0, len(b) - 1))
        if op == "flip":
            b[i] = draw(st.integers(0, 255))
        elif op == "delete":
            del b[i:i + draw(st.integers(1, 64))]
        elif op == "insert":
            b[i:i] = draw(st.binary(min_size=1, max_size=16))
        else:
            del b[i:]
    return bytes(b)


YAML_VALUES = st.one_of(
    st.sampled_from(["", "x", "08:00", "25:99", "5e-2", None, True, [], {}, [1, 2], [[0, 0]], 1e308, -1, 0,
                     0.0, 10 ** 8, 10 ** 400, float("nan"), float("inf"), [1e6, -1e6, 1e6, 1e6]]),
    st.integers(-10 ** 9, 10 ** 9), st.floats(allow_nan=True, allow_infinity=True))


def _leaves(node, path=()):
    """Paths of every value in a parsed YAML document."""
    out = [path] if path else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _leaves(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _leaves(v, path + (i,))
    return out


@st.composite
def yaml_mutation(draw, text: str):
    """The YAML document ``text`` with a few values replaced by odd ones or keys removed, dumped again: gets
    past the YAML parser to the checks of every key."""
    import copy

    import yaml

    doc = copy.deepcopy(yaml.safe_load(text))
    for _ in range(draw(st.integers(1, 3))):
        paths = _leaves(doc)
        path = draw(st.sampled_from(paths))
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        if draw(st.booleans()) and isinstance(parent, dict):
            del parent[path[-1]]
        else:
            parent[path[-1]] = draw(YAML_VALUES)
    return yaml.safe_dump(doc, sort_keys=False)


def _allowed(fn, *args, **kwargs):
    """Call ``fn``: a result or a DyngridError is fine; any other exception propagates (and fails)."""
    try:
        return fn(*args, **kwargs)
    except DyngridError:
        return None


def _cli(argv, inputs):
    """Run ``dyngrid argv``: exit 0, or 1 with one error line; the files ``inputs`` keep their bytes."""
    before = {p: Path(p).read_bytes() for p in inputs}
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as e:  # argparse: an option value that is not even of the option's type
            rc = e.code
    text = err.getvalue()
    assert "Traceback" not in text
    if rc == 1:
        assert len([ln for ln in text.splitlines() if ln.startswith("dyngrid: error:")]) == 1, text
    else:
        assert rc in (0, 2), (rc, text)
    for p, b in before.items():
        assert Path(p).read_bytes() == b, f"{p} changed"
    return rc


@contextlib.contextmanager
def _room():
    """A temporary copy of the valid room files."""
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / "in"
        shutil.copytree(DATA, d)
        yield d


# ------------------------------------------------------------------------------------------- readers
ROOM_LOG = (DATA / "room.log").read_text()
ROOM_YAML = (DATA / "room.yaml").read_text()
ROOM_PGM = (DATA / "room.pgm").read_bytes()
ROOM_TUM = (DATA / "room.tum").read_text()
ROOM_REL = (DATA / "room.rel").read_text() * 3
WORLD = (DATA / "world_ok.yaml").read_text()


def _carmen(text):
    from dyngrid.io.carmen import read_scanlog

    with _room() as d, memory_cap():
        (d / "f.log").write_text(text, encoding="latin-1", errors="replace")
        for lenient in (False, True):
            log = _allowed(read_scanlog, d / "f.log", lenient=lenient)
            if log is not None:
                assert np.isfinite(log.ranges).all() and log.laser.max_range > 0
                assert np.isfinite(log.laser.max_range) and log.num_beams >= 1
        _cli(["map", d / "f.log", "--out", d / "m.yaml", "--resolution", "0.1"], [d / "f.log"])
        _cli(["learn", d / "f.log", "--map", d / "room.yaml", "--out", d / "g.npz"],
             [d / "f.log", d / "room.yaml", d / "room.pgm"])
        _cli(["slam", d / "f.log", "--out", d / "s.tum", "--method", "rbpf", "--particles", "3"], [d / "f.log"])


def _map_yaml(text):
    from dyngrid.io.mapserver import load_map

    with _room() as d, memory_cap():
        (d / "m.yaml").write_text(text, encoding="utf-8", errors="replace")
        gm = _allowed(load_map, d / "m.yaml")
        if gm is not None:
            assert gm.resolution > 0 and np.isfinite(gm.origin).all()
        _cli(["show", d / "m.yaml", "--out", d / "x.png"], [d / "m.yaml", d / "room.pgm"])


def _pgm(data):
    from dyngrid.io.mapserver import load_map

    with _room() as d, memory_cap():
        (d / "room.pgm").write_bytes(data)
        gm = _allowed(load_map, d / "room.yaml")
        if gm is not None:
            assert gm.prob.size <= MAX_IMAGE_PIXELS


def _tum(text):
    from dyngrid.io.tum import read_tum

    with _room() as d, memory_cap():
        (d / "t.tum").write_text(text, encoding="latin-1", errors="replace")
        r = _allowed(read_tum, d / "t.tum")
        if r is not None:
            assert np.isfinite(r[0]).all() and np.isfinite(r[1]).all()
        _cli(["evaluate", d / "t.tum", "--reference", d / "room.tum", "--relations", d / "room.rel"],
             [d / "t.tum"])


def _relations(text):
    from dyngrid.io.relations import read_relations

    with _room() as d, memory_cap():
        (d / "r.rel").write_text(text, encoding="latin-1", errors="replace")
        r = _allowed(read_relations, d / "r.rel")
        if r is not None:
            assert np.isfinite(r.delta).all()
        _cli(["evaluate", d / "room.tum", "--relations", d / "r.rel"], [d / "r.rel"])


def _world(text):
    from dyngrid.sim.world import load_world

    with _room() as d, memory_cap():
        (d / "w.yaml").write_text(text, encoding="utf-8", errors="replace")
        w = _allowed(load_world, d / "w.yaml")
        if w is not None:
            assert w.resolution > 0 and w.laser.beams >= 1
            # (simulating the accepted worlds is left out: a valid world can take minutes to simulate)


# ------------------------------------------------------------------------------------------- .npz
_GOOD_NPZ = {}
with np.load(DATA / "room_dynamic.npz") as _z:
    _GOOD_NPZ.update({k: _z[k] for k in _z.files})

WEIRD = st.one_of(
    st.sampled_from([np.str_("x"), np.float64("nan"), np.float64("inf"), np.int64(-1), np.zeros(0),
                     np.zeros((3, 3)), np.array([1.0, 2.0]), np.zeros((40, 41)), np.full((40, 40), -1.0),
                     np.full((40, 40), 2.0), np.full((40, 40), np.nan), np.zeros((40, 40), dtype=np.complex128),
                     np.array([40, 40, 1]), np.array([10 ** 6, 10 ** 6]), np.array([0, 40]),
                     np.array(["a", "b"]), np.bool_(True), np.zeros((40, 40), dtype=np.float16)]),
    st.floats(allow_nan=True, allow_infinity=True).map(np.float64),
    st.integers(-2 ** 62, 2 ** 62).map(np.int64))


def _write_npz(path, members, huge=None):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for k, v in members.items():
            buf = io.BytesIO()
            if k == huge:  # a header that claims an enormous array, with a few bytes behind it
                np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False,
                                                           "shape": (10 ** 5, 10 ** 5)})
                buf.write(bytes(64))
            else:
                np.lib.format.write_array(buf, np.asanyarray(v), allow_pickle=False)
            zf.writestr(k + ".npy", buf.getvalue())


@st.composite
def npz_mutation(draw):
    members = dict(_GOOD_NPZ)
    keys = sorted(members)
    for _ in range(draw(st.integers(1, 3))):
        k = draw(st.sampled_from(keys))
        op = draw(st.sampled_from(["replace", "replace", "drop"]))
        if op == "drop":
            members.pop(k, None)
        else:
            members[k] = draw(WEIRD)
    huge = draw(st.one_of(st.none(), st.sampled_from(keys)))
    return members, huge


def _npz(case):
    from dyngrid.hmm.dynamic_grid import load_dynamic

    members, huge = case
    with _room() as d, memory_cap():
        _write_npz(d / "g.npz", members, huge)
        g = _allowed(load_dynamic, d / "g.npz")
        if g is not None:
            assert np.isfinite(g.last_time) and g.resolution > 0
            assert np.isfinite(g.entry_rate).all() and (g.entry_rate >= 0).all()
        _cli(["show", d / "g.npz", "--out", d / "x.png"], [d / "g.npz"])


def _npz_bytes(data):
    from dyngrid.hmm.dynamic_grid import load_dynamic

    with _room() as d, memory_cap():
        (d / "g.npz").write_bytes(data)
        _allowed(load_dynamic, d / "g.npz")


# ------------------------------------------------------------------------------------------- bags
def _bag_bytes():
    pytest.importorskip("rosbags")
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.rosbag import write_rosbag

    with tempfile.TemporaryDirectory() as tmp:
        write_rosbag(Path(tmp) / "r.bag", read_scanlog(DATA / "room.log"))
        return (Path(tmp) / "r.bag").read_bytes()


def _bag(data):
    from dyngrid.io.rosbag import read_rosbag

    with _room() as d, memory_cap():
        (d / "r.bag").write_bytes(data)
        log = _allowed(read_rosbag, d / "r.bag")
        if log is not None:
            assert log.num_beams >= 1
        _cli(["convert", d / "r.bag", "--out", d / "r.log"], [d / "r.bag"])


# ------------------------------------------------------------------------------------------- options
OPTION_VALUES = st.sampled_from(["-1", "0", "1", "3", "-100", "1e308", "nan", "inf", "-inf", "1000000000000",
                                 "abc", "0.5", "-0.5", "9", "100000"])


@st.composite
def localize_options(draw):
    opts = []
    for name in draw(st.lists(st.sampled_from(["--seed", "--particles", "--beams", "--update-min-d",
                                               "--update-min-a", "--resample-ratio", "--likelihood-scale",
                                               "--sigma", "--crossover", "--max-range", "--start", "--stop",
                                               "--prior-clip", "--min-experiences", "--reject-prob"]),
                              min_size=1, max_size=3, unique=True)):
        opts += [name, draw(OPTION_VALUES)]
    return opts


def _localize(opts):
    with _room() as d, memory_cap():
        inputs = [d / "room.log", d / "room.yaml", d / "room.pgm"]
        _cli(["localize", d / "room.log", "--map", d / "room.yaml", "--out", d / "t.tum", "--stats",
              d / "s.json", "--particles", "20", *opts], inputs)


@st.composite
def map_options(draw):
    opts = []
    for name in draw(st.lists(st.sampled_from(["--resolution", "--margin", "--max-range", "--miss-range"]),
                              min_size=1, max_size=3, unique=True)):
        opts += [name, draw(OPTION_VALUES)]
    return opts


def _map_cli(opts):
    with _room() as d, memory_cap():
        _cli(["map", d / "room.log", "--out", d / "m.yaml", *opts], [d / "room.log"])


# ------------------------------------------------------------------------------------------- the tests
TARGETS = {
    "carmen": (text_mutation(ROOM_LOG), _carmen),
    "map_yaml": (st.one_of(text_mutation(ROOM_YAML), yaml_mutation(ROOM_YAML)), _map_yaml),
    "pgm": (byte_mutation(ROOM_PGM), _pgm),
    "tum": (text_mutation(ROOM_TUM), _tum),
    "relations": (text_mutation(ROOM_REL), _relations),
    "world": (st.one_of(text_mutation(WORLD), yaml_mutation(WORLD)), _world),
    "npz": (npz_mutation(), _npz),
    "npz_bytes": (byte_mutation((DATA / "room_dynamic.npz").read_bytes()), _npz_bytes),
    "localize_options": (localize_options(), _localize),
    "map_options": (map_options(), _map_cli),
}


def _make(name, strategy, fn, n, slow):
    test = _settings(n)(given(strategy)(fn))
    test.__name__ = f"test_fuzz_{name}{'_long' if slow else ''}"
    return pytest.mark.slow(test) if slow else test


for _name, (_strategy, _fn) in TARGETS.items():
    globals()[f"test_fuzz_{_name}"] = _make(_name, _strategy, _fn, FAST, False)
    globals()[f"test_fuzz_{_name}_long"] = _make(_name, _strategy, _fn, LONG, True)


def test_fuzz_bag():
    data = _bag_bytes()
    _settings(FAST)(given(byte_mutation(data))(_bag))()


@pytest.mark.slow
def test_fuzz_bag_long():
    data = _bag_bytes()
    _settings(LONG)(given(byte_mutation(data))(_bag))()


def test_valid_seeds_are_accepted():
    """The unmutated files are read (so the fuzz tests start from valid inputs, not from errors)."""
    from dyngrid.hmm.dynamic_grid import load_dynamic
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.mapserver import load_map
    from dyngrid.io.relations import read_relations
    from dyngrid.io.tum import read_tum
    from dyngrid.sim.world import load_world

    assert len(read_scanlog(DATA / "room.log")) == 6
    assert load_map(DATA / "room.yaml").shape == (40, 40)
    assert read_tum(DATA / "room.tum")[0].size == 6
    assert len(read_relations(DATA / "room.rel")) == 1
    assert load_world(DATA / "world_ok.yaml").laser.beams == 36
    assert load_dynamic(DATA / "room_dynamic.npz").shape == (40, 40)
