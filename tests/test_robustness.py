"""The malformed inputs of issue 28, one by one, through the command line (tests/data/robustness/).

Every case must end in one line ``dyngrid: error: ...`` naming the file, line, field or option, exit status 1,
no traceback, and leave every input file byte for byte as it was.  The inputs that used to exhaust memory run
in a subprocess under an address-space limit and must stay below 1 GB of peak RSS.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from dyngrid.cli.main import main

DATA = Path(__file__).parent / "data" / "robustness"


@pytest.fixture()
def d(tmp_path):
    """A copy of the regression files (the commands run on the copy; the test compares its bytes)."""
    out = tmp_path / "in"
    shutil.copytree(DATA, out)
    return out


def _digest(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def refused(argv, capsys, root: Path, *expect) -> str:
    """Run ``dyngrid argv``; it must fail with one error line containing every string of ``expect`` and change
    no file under ``root``."""
    before = _digest(root)
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("dyngrid: error:")]
    assert rc == 1, (rc, err)
    assert "Traceback" not in err
    assert len(lines) == 1, err
    for e in expect:
        assert e in lines[0], (e, lines[0])
    assert _digest(root) == before, "an input file changed"
    return lines[0]


LOC = ["--particles", "20", "--update-min-d", "0", "--update-min-a", "0"]


# ------------------------------------------------------------------------------------------- outputs
def test_localize_out_is_the_log(d, capsys):
    refused(["localize", d / "room.log", "--map", d / "room.yaml", "--out", d / "room.log", "--stats",
             d.parent / "s.json", *LOC], capsys, d, "--out", "would overwrite the input LOG")


def test_localize_out_is_the_reference_or_a_link_to_it(d, capsys):
    refused(["localize", d / "room.log", "--map", d / "room.yaml", "--reference", d / "room.tum", "--out",
             d / "room.tum", "--stats", d.parent / "s.json", *LOC], capsys, d, "would overwrite the input --reference")
    (d.parent / "link.tum").symlink_to(d / "room.tum")
    refused(["localize", d / "room.log", "--map", d / "room.yaml", "--reference", d / "room.tum", "--out",
             d.parent / "link.tum", "--stats", d.parent / "s.json", *LOC], capsys, d, "--reference")


def test_localize_stats_is_the_map_and_outputs_collide(d, capsys):
    refused(["localize", d / "room.log", "--map", d / "room.yaml", "--out", d.parent / "t.tum", "--stats",
             d / "room.yaml", *LOC], capsys, d, "--stats", "would overwrite the input --map")
    refused(["localize", d / "room.log", "--map", d / "room.yaml", "--out", d.parent / "t.tum", "--stats",
             d.parent / "t.tum", *LOC], capsys, d, "--stats")
    refused(["localize", d / "room.log", "--map", d / "room.yaml", "--method", "rbpf-hmm", "--dynamic",
             d / "room_dynamic.npz", "--out", d.parent / "t.tum", "--stats", d.parent / "s.json", "--map-out",
             d.parent / "m.yaml", "--plot", d.parent / "m.png", *LOC], capsys, d, "name the same file")
    refused(["localize", d / "room.log", "--map", d / "room.yaml", "--out", d.parent / "t.tum", "--stats",
             d.parent / "s.json", "--method", "rbpf-hmm", "--dynamic", d / "room_dynamic.npz", "--map-out",
             d / "room.yaml", *LOC], capsys, d, "--map-out", "would overwrite the input --map")


def test_other_commands_refuse_to_overwrite(d, capsys):
    refused(["learn", d / "room.log", "--map", d / "room.yaml", "--out", d / "room.log"], capsys, d,
            "would overwrite the input LOG")
    refused(["learn", d / "room.log", "--map", d / "room.yaml", "--out", d.parent / "x.log"], capsys, d, ".npz")
    refused(["slam", d / "room.log", "--out", d / "room.log"], capsys, d, "--out", "would overwrite")
    refused(["slam", d / "room.log", "--out", d.parent / "s.tum", "--corrected-log", d / "room.log"], capsys, d,
            "--corrected-log", "would overwrite the input LOG")
    refused(["map", d / "room.log", "--out", d / "room.log"], capsys, d, "would overwrite")
    refused(["map", d / "room.log", "--out", d.parent / "m.yaml", "--png", d / "room.log"], capsys, d, "--png",
            "would overwrite")
    refused(["map", d / "room.log", "--out", d.parent / "x.txt"], capsys, d, "--out", ".yaml")
    refused(["map", d / "room.log", "--out", d.parent / "m.yaml", "--png", d.parent / "x.pgm"], capsys, d, ".png")
    refused(["show", d / "room.yaml", "--out", d / "room.pgm"], capsys, d, "--out", "would overwrite")
    refused(["show", d / "room.yaml", "--out", d.parent / "room.pgm"], capsys, d, "--out", ".png")
    refused(["sessions", "concat", d / "room.log", "--out", d / "room.log"], capsys, d, "would overwrite")
    refused(["localize", d / "room.log", "--map", d / "room.yaml", "--out", d.parent / "t.tum", "--stats",
             d.parent / "s.json", "--plot", d / "x.log", *LOC], capsys, d, "--plot", ".png")
    refused(["localize", d / "room.log", "--map", d / "room.yaml", "--out", d.parent / "t.tum", "--stats",
             d.parent / "s.json", "--method", "rbpf-hmm", "--dynamic", d / "room_dynamic.npz", "--map-out",
             d.parent / "now.png", *LOC], capsys, d, "--map-out", ".yaml")


def test_output_under_a_file_or_in_a_missing_directory(d, capsys):
    refused(["map", d / "room.log", "--out", d / "room.log" / "m.yaml"], capsys, d, "is a file, not a directory")
    refused(["map", d / "room.log", "--out", d.parent / "nowhere" / "m.yaml"], capsys, d, "does not exist")
    refused(["experiment", "report", "--out", d / "room.log"], capsys, d, "is a file, expected a directory")
    refused(["simulate", "world", d / "world_ok.yaml", "--out", d / "room.log"], capsys, d, "expected a directory")


def test_convert_bag_onto_itself(d, capsys):
    pytest.importorskip("rosbags")
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.rosbag import write_rosbag

    write_rosbag(d / "run.bag", read_scanlog(d / "room.log"))
    refused(["convert", d / "run.bag", "--out", d / "run.bag"], capsys, d, "would overwrite the input IN")


def test_writes_are_atomic(tmp_path):
    """A writer that fails half way leaves the old file (and no temporary file) behind."""
    from dyngrid.io.outputs import atomic_open

    p = tmp_path / "x.tum"
    p.write_text("old\n")
    with pytest.raises(RuntimeError):
        with atomic_open(p, "w") as fh:
            fh.write("new, half")
            raise RuntimeError("interrupted")
    assert p.read_text() == "old\n"
    assert [q.name for q in tmp_path.iterdir()] == ["x.tum"]
    with atomic_open(p, "w") as fh:
        fh.write("new\n")
    assert p.read_text() == "new\n" and [q.name for q in tmp_path.iterdir()] == ["x.tum"]


# ------------------------------------------------------------------------------------------- tracebacks
def test_flaser_zero_beams(d, capsys):
    refused(["map", d / "flaser_zero_beams.log", "--out", d.parent / "m.yaml"], capsys, d,
            "flaser_zero_beams.log:11:", "FLASER num_readings", "integer >= 1")


@pytest.mark.parametrize("name, field", [("npz_format_string.npz", "format"),
                                         ("npz_last_time_vector.npz", "last_time"),
                                         ("npz_resolution_string.npz", "resolution"),
                                         ("npz_entry_rate_string.npz", "entry_rate"),
                                         ("npz_last_time_nan.npz", "last_time")])
def test_npz_scalar_keys(d, capsys, name, field):
    refused(["show", d / name, "--out", d.parent / "x.png"], capsys, d, name, f": {field}:")


def test_options_out_of_range(d, capsys):
    base = ["localize", d / "room.log", "--map", d / "room.yaml", "--out", d.parent / "t.tum", "--stats",
            d.parent / "s.json"]
    refused([*base, "--seed", "-1"], capsys, d, "--seed must be >= 0")
    refused([*base, "--particles", "1000000000000"], capsys, d, "--particles", "MAX_PARTICLES")
    refused([*base, "--beams", "100000"], capsys, d, "--beams", "MAX_BEAMS")
    refused([*base, "--beams", "9"], capsys, d, "--beams 9 is more than the 8 beams")
    refused([*base, "--alphas", "-1,0.2,0.2,0.2"], capsys, d, "alpha1")
    refused(["map", d / "room.log", "--out", d.parent / "m.yaml", "--margin", "-100"], capsys, d, "--margin")
    refused(["evaluate", d / "room.tum", "--reference", d / "room.tum", "--tol", "-1"], capsys, d, "--tol")
    refused(["slam", d / "room.log", "--out", d.parent / "s.tum", "--seed", "-1"], capsys, d, "--seed")
    refused(["simulate", "world", d / "world_ok.yaml", "--out", d.parent / "w", "--seed", "-3"], capsys, d, "--seed")


def _day(d, start_s):
    day = d.parent / "day"
    day.mkdir()
    shutil.copy(d / "room.log", day / "s1.log")
    (day / "manifest.json").write_text(json.dumps({"resolution": 0.1, "sessions": [
        {"name": "s1", "log": "s1.log", "start_s": start_s}]}))
    return day


def test_manifest_start_s_not_a_number(d, capsys):
    day = _day(d, "soon")
    refused(["experiment", "tracking", "--data", day, "--out", d.parent / "r", "--runs", "1"], capsys, day,
            "manifest.json", "sessions[0].start_s", "'soon'")


def _runs_csv(path, rows):
    from dyngrid.experiments.execute import format_header, format_row
    from dyngrid.experiments.runs import COLUMNS

    path.parent.mkdir(parents=True, exist_ok=True)
    text = format_header()
    for r in rows:
        text += format_row(r) if isinstance(r, dict) else r
    path.write_text(text)
    return COLUMNS


def _row(run, **kw):
    return dict(session="s1", method="mcl-s", mode="tracking", run=run, experiment="tracking", failure=False,
                **kw)


def test_runs_csv_corrupt_row(d, capsys):
    res = d.parent / "r"
    cols = _runs_csv(res / "tracking" / "runs.csv", [_row(0)])
    good = (res / "tracking" / "runs.csv").read_text().splitlines()[1].split(",")
    good[list(cols).index("run")] = "x"
    with open(res / "tracking" / "runs.csv", "a") as fh:
        fh.write(",".join(good) + "\n")
    refused(["experiment", "report", "--out", res], capsys, res, "runs.csv:3:", "run:", "'x'")


def test_runs_csv_duplicate_rows_count_once(tmp_path):
    from dyngrid.experiments.execute import read_rows

    p = tmp_path / "runs.csv"
    _runs_csv(p, [_row(0), _row(1), _row(0)])
    said = []
    rows = read_rows(p, warn=said.append)
    assert [r["run"] for r in rows] == [0, 1]
    assert len(said) == 1 and f"{p}:4:" in said[0] and "repeats line 2" in said[0]


def test_runs_csv_header_names_the_column(tmp_path):
    from dyngrid.errors import InputError
    from dyngrid.experiments.execute import read_rows
    from dyngrid.experiments.runs import COLUMNS

    p = tmp_path / "runs.csv"
    cols = list(COLUMNS)
    cols[3] = cols[3] + "x"
    p.write_text(",".join(cols) + "\n")
    with pytest.raises(InputError, match=f"column 4 is '{cols[3]}', this dyngrid's is '{list(COLUMNS)[3]}'"):
        read_rows(p)


def test_one_writer_per_results_directory(tmp_path, capsys):
    """A second process on a locked results directory gets one line naming the first; a killed holder's lock
    is taken over."""
    from dyngrid.experiments.lock import results_lock

    res = tmp_path / "r"
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sys, time
        from dyngrid.experiments.lock import results_lock
        with results_lock({str(res)!r}):
            print("locked", flush=True)
            time.sleep(60)
        """)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        line = refused(["experiment", "report", "--out", res], capsys, res, "in use by dyngrid process",
                       str(holder.pid))
        assert str(res) in line
    finally:
        holder.kill()
        holder.wait()
    with results_lock(res):  # the kernel dropped the killed process's lock
        pass
    assert not (res / ".lock").exists()


# ------------------------------------------------------------------------------------------- accepted garbage
@pytest.mark.parametrize("name, expect", [
    ("cut_last_number.log", ("cut_last_number.log:20:", "no end of line")),
    ("max_range_inf.log", ("robot_front_laser_max", "finite")),
    ("robotlaser_res0.log", ("robotlaser_res0.log:2:", "angular_resolution")),
    ("nan_range.log", ("nan_range.log:8:", "range[1]")),
    ("underscore_range.log", ("underscore_range.log:8:", "range[1]", "'1_0'")),
])
def test_logs_refused(d, capsys, name, expect):
    refused(["map", d / name, "--out", d.parent / "m.yaml"], capsys, d, *expect)


def test_cut_log_lenient_reads_the_rest(d):
    from dyngrid.io.carmen import read_scanlog

    log = read_scanlog(d / "cut_last_number.log", lenient=True)
    assert len(log) == 5 and log.skipped == 1


def test_map_origin_and_tum_stamp_and_relations(d, capsys):
    refused(["show", d / "map_origin_huge.yaml", "--out", d.parent / "x.png"], capsys, d,
            "map_origin_huge.yaml", "origin", "MAX_COORDINATE_M")
    refused(["evaluate", d / "tum_bad_stamp.tum", "--reference", d / "room.tum"], capsys, d,
            "tum_bad_stamp.tum:2:", "timestamp", "'9_7_6'")
    refused(["evaluate", d / "room.tum", "--relations", d / "rel_nan.rel"], capsys, d, "rel_nan.rel:1:", "x")
    refused(["show", d / "map_dup_key.yaml", "--out", d.parent / "x.png"], capsys, d, "map_dup_key.yaml:8:",
            "duplicate key 'resolution'")


def test_world_duplicate_name(d, capsys):
    refused(["simulate", "world", d / "world_dup_name.yaml", "--out", d.parent / "w"], capsys, d,
            "world_dup_name.yaml:2:", "duplicate key 'name'")


# ------------------------------------------------------------------------------------------- smaller
def test_yaml12_exponent_floats(d):
    from dyngrid.io.mapserver import load_map
    from dyngrid.sim.world import load_world

    assert load_map(d / "map_resolution_exp.yaml").resolution == 0.1
    assert load_world(d / "world_resolution_exp.yaml").resolution == 0.1


def test_broken_ros2_metadata_is_one_line(d, capsys):
    pytest.importorskip("rosbags")
    bag = d / "bag2"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: [\n  : :\n")
    refused(["map", bag, "--out", d.parent / "m.yaml"], capsys, d, "bag2", "not a readable ROS bag")


# ------------------------------------------------------------------------------------------- memory
MEMORY_CASES = [
    (["show", "{d}/npz_huge_member.npz", "--out", "{o}/x.png"], ("entry_rate", "MAX_ARRAY_BYTES")),
    (["show", "{d}/pgm_huge.yaml", "--out", "{o}/x.png"], ("100000 x 100000", "MAX_IMAGE_PIXELS")),
    (["simulate", "world", "{d}/world_rate.yaml", "--out", "{o}/w1"], ("laser.rate_hz", "scans")),
    (["simulate", "world", "{d}/world_bounds.yaml", "--out", "{o}/w2"], ("resolution", "MAX_GRID_CELLS")),
    (["simulate", "world", "{d}/world_beams.yaml", "--out", "{o}/w3"], ("laser.beams", "MAX_BEAMS")),
]

_CHILD = """
import json, resource, sys, io, contextlib
resource.setrlimit(resource.RLIMIT_AS, (3 * 1024 ** 3, resource.getrlimit(resource.RLIMIT_AS)[1]))
from dyngrid.cli.main import main
out = []
for argv in json.loads(sys.argv[1]):
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except BaseException as e:  # a MemoryError here is the failure this test is for
            rc = repr(e)
    out.append([rc, err.getvalue()])
# VmHWM: this process image's peak RSS (getrusage's ru_maxrss keeps the forking pytest's peak across exec)
hwm = next(int(ln.split()[1]) for ln in open("/proc/self/status") if ln.startswith("VmHWM:"))
print(json.dumps({"results": out, "maxrss_kb": hwm}))
"""


def test_small_files_cannot_exhaust_memory(d):
    """Each of these asked for 4-5 GB; now each is refused by its header or its named limit, in a process whose
    address space is capped at 3 GB, and the process's peak RSS stays under 1 GB."""
    o = d.parent
    argvs = [[a.format(d=d, o=o) for a in argv] for argv, _ in MEMORY_CASES]
    before = _digest(d)
    proc = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(argvs)], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    rep = json.loads(proc.stdout.strip().splitlines()[-1])
    for (argv, expect), (rc, err) in zip(MEMORY_CASES, rep["results"]):
        assert rc == 1, (argv, rc, err)
        assert "Traceback" not in err and err.count("\n") == 1, err
        for e in expect:
            assert e in err, (e, err)
    assert rep["maxrss_kb"] < 1024 * 1024, rep["maxrss_kb"]
    assert _digest(d) == before


def test_npz_header_checked_before_inflating(tmp_path):
    """A member that inflates to more than MAX_ARRAY_BYTES is refused from the zip directory and its header."""
    import zipfile

    from dyngrid.errors import InputError
    from dyngrid.hmm.dynamic_grid import load_dynamic
    from dyngrid.limits import MAX_ARRAY_BYTES

    p = tmp_path / "bomb.npz"
    n = MAX_ARRAY_BYTES // 8 + 1024
    with zipfile.ZipFile(p, "w", zipfile.ZIP_DEFLATED) as zf:
        with zf.open("entry_rate.npy", "w", force_zip64=True) as fh:
            np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False, "shape": (n,)})
            chunk = bytes(1 << 24)
            left = n * 8
            while left > 0:
                fh.write(chunk[:min(left, len(chunk))])
                left -= len(chunk)
    assert p.stat().st_size < MAX_ARRAY_BYTES // 100  # small on disk
    with pytest.raises(InputError, match="entry_rate: (member inflates|array of shape)"):
        load_dynamic(p)


def _per_pixel(img_path, meta):
    """map_server's rule pixel by pixel in float64 (the oracle of the lookup-table reader)."""
    from PIL import Image

    with Image.open(img_path) as im:
        has_alpha = "A" in im.getbands()
        rgba = np.asarray(im.convert("RGBA") if has_alpha else im.convert("RGB"), dtype=np.float64)
    arr = rgba[..., :3].mean(axis=-1)
    alpha = rgba[..., 3] if has_alpha else None
    if meta["mode"] == "raw":
        prob = np.where(arr <= 100, arr / 100.0, np.nan)
    else:
        occ = arr / 255.0 if meta["negate"] else (255.0 - arr) / 255.0
        ot, ft = meta["occupied_thresh"], meta["free_thresh"]
        prob = np.full(arr.shape, np.nan)
        mid = (occ >= ft) & (occ <= ot)
        if meta["mode"] == "scale":
            prob[mid] = np.floor(99.0 * (occ[mid] - ft) / (ot - ft)) / 100.0
        prob[occ > ot] = 1.0
        prob[occ < ft] = 0.0
        if meta["mode"] == "scale" and alpha is not None:
            prob[alpha == 0] = np.nan
    return np.flipud(prob).astype(np.float32)


@pytest.mark.parametrize("pil_mode", ["L", "LA", "RGB", "RGBA", "P"])
@pytest.mark.parametrize("map_mode, negate", [("trinary", 0), ("trinary", 1), ("scale", 0), ("raw", 0)])
def test_map_pixels_lookup_matches_per_pixel_rule(tmp_path, pil_mode, map_mode, negate):
    """load_map looks each pixel value up in a table (a few bytes per pixel); it must give exactly what the
    rule gives pixel by pixel, for every value and alpha, in every image mode."""
    from PIL import Image

    from dyngrid.io.mapserver import load_map, read_map_yaml

    rng = np.random.default_rng(7)
    data = rng.integers(0, 256, size=(37, 23, 4), dtype=np.uint8)
    data[0, :16, :3] = np.arange(0, 256, 17, dtype=np.uint8)[:16, None]  # thresholds' neighbourhoods
    data[..., 3] = np.where(rng.random((37, 23)) < 0.3, 0, data[..., 3])
    base = Image.fromarray(data, "RGBA")
    im = base.convert(pil_mode) if pil_mode != "P" else base.convert("RGB").quantize(64)
    im.save(tmp_path / "m.png")
    (tmp_path / "m.yaml").write_text(f"image: m.png\nresolution: 0.1\norigin: [0, 0, 0]\nmode: {map_mode}\n"
                                     f"negate: {negate}\noccupied_thresh: 0.65\nfree_thresh: 0.2\n")
    got = load_map(tmp_path / "m.yaml").prob
    want = _per_pixel(tmp_path / "m.png", read_map_yaml(tmp_path / "m.yaml"))
    np.testing.assert_array_equal(got, want)


def test_largest_map_image_loads_in_bounded_memory(tmp_path):
    """A map image of MAX_IMAGE_PIXELS (a few KB as a PNG) loads in a process with a peak RSS under 1 GB."""
    from PIL import Image

    from dyngrid.limits import MAX_IMAGE_PIXELS

    n = int(MAX_IMAGE_PIXELS ** 0.5)
    a = np.full((n, n), 254, np.uint8)
    a[0, :] = a[-1, :] = a[:, 0] = a[:, -1] = 0
    Image.fromarray(a).save(tmp_path / "big.png")
    (tmp_path / "big.yaml").write_text("image: big.png\nresolution: 0.05\norigin: [0, 0, 0]\n")
    code = textwrap.dedent(f"""
        from dyngrid.io.mapserver import load_map
        g = load_map({str(tmp_path / 'big.yaml')!r})
        hwm = next(int(ln.split()[1]) for ln in open("/proc/self/status") if ln.startswith("VmHWM:"))
        print(g.prob.shape[0], g.prob.shape[1], int((g.prob == 1).sum()), hwm)
        """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    h, w, occupied, hwm_kb = map(int, out.stdout.split())
    assert (h, w) == (n, n) and occupied == 4 * n - 4
    assert hwm_kb < 1024 * 1024, hwm_kb
