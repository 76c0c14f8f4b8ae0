"""Several simulated days: per-day schedules in world files, the parking lot's weekly process, the manifest."""

import datetime
import json
from pathlib import Path

import numpy as np
import pytest

from dyngrid.cli.main import main
from dyngrid.errors import InputError
from dyngrid.sim.day import simulate_day, simulate_days
from dyngrid.sim.parking import parking_lot_dict
from dyngrid.sim.world import load_world, world_from_dict

ROOT = Path(__file__).resolve().parents[1]

WORLD = """\
name: tiny
bounds: [0, 0, 10, 10]
start_date: "2026-06-05"
static:
  - {name: wall, polygon: [[0, 0], [10, 0], [10, 0.2]]}
semi_static:
  - name: crate
    rectangle: {center: [5, 5], size: [1, 1]}
    present:
      weekdays: [["08:00", "17:00"]]
      sat: [["09:00", "10:00"]]
      dates: {"2026-06-08": []}
  - name: bin
    circle: {center: [3, 5], radius: 0.3}
    present: [["00:00", "24:00"]]
robot: {route: [[1, 1], [9, 1]]}
sessions: [{name: a, start: "08:30"}, {name: b, start: "09:30"}]
"""


def _files(d):
    return {p.name: p.read_bytes() for p in sorted(Path(d).iterdir())}


def test_per_day_schedule_resolves_by_date(tmp_path):
    p = tmp_path / "w.yaml"
    p.write_text(WORLD)
    w = load_world(p)
    crate = w.semi_static[0]
    when = {date: w.on_date(date).semi_static[0] for date in
            (datetime.date(2026, 6, d) for d in (5, 6, 7, 8, 9))}  # Fri Sat Sun Mon(dates: absent) Tue
    assert [o.present_at(8.5 * 3600) for o in when.values()] == [True, False, False, False, True]
    assert [o.present_at(9.5 * 3600) for o in when.values()] == [True, True, False, False, True]
    # the world as loaded holds the start date's intervals (a Friday: weekdays)
    np.testing.assert_allclose(crate.present, [[8 * 3600, 17 * 3600]])
    assert w.on_date(datetime.date(2026, 6, 6)).semi_static[1].present_at(3 * 3600)  # a plain list: every day


def test_world_over_days_manifest(tmp_path):
    p = tmp_path / "w.yaml"
    p.write_text(WORLD)
    man = simulate_days(load_world(p), tmp_path / "out", 4, seed=1)
    names = [s["name"] for s in man["sessions"]]
    assert names == [f"d{d:02d}_{s}" for d in (1, 2, 3, 4) for s in ("a", "b")]
    assert [s["weekday"] for s in man["sessions"][::2]] == ["Fri", "Sat", "Sun", "Mon"]
    crate = [("crate" in s["semi_static_names"]) for s in man["sessions"]]
    assert crate == [True, True, False, True, False, False, False, False]
    # absolute times: the same hour each day, one day apart
    t0 = np.array([s["timestamp0"] for s in man["sessions"]])
    np.testing.assert_allclose(t0[2::2] - t0[:-2:2], 86400.0, atol=1.0)
    assert man["sessions"][0]["timestamp0"] == pytest.approx(
        datetime.datetime(2026, 6, 5, 8, 30, tzinfo=datetime.timezone.utc).timestamp(), abs=1.0)
    assert [s["t_abs_s"] for s in man["sessions"][:3]] == [8.5 * 3600, 9.5 * 3600, 86400 + 8.5 * 3600]
    assert man["start_date"] == "2026-06-05" and [d["date"] for d in man["days"]][-1] == "2026-06-08"
    for s in man["sessions"]:
        assert (tmp_path / "out" / s["log"]).exists() and (tmp_path / "out" / s["map"]).exists()
    # the days join into one run: every session in the manifest's order, time increasing
    from dyngrid.io.carmen import read_scanlog

    assert main(["sessions", "concat", str(tmp_path / "out"), "--out", str(tmp_path / "all.log")]) == 0
    joined = read_scanlog(tmp_path / "all.log")
    assert len(joined) == sum(s["scans"] for s in man["sessions"])
    assert np.all(np.diff(joined.timestamps) > 0)


def test_one_day_is_the_single_day(tmp_path):
    w = world_from_dict(parking_lot_dict(sessions=1, start_hour=12, duration=8.0))
    simulate_day(w, tmp_path / "a", seed=3)
    simulate_days(w, tmp_path / "b", 1, seed=3)
    assert _files(tmp_path / "a") == _files(tmp_path / "b")


def _lot(start_date, sessions=1, start_hour=11.0, duration=6.0):
    doc = parking_lot_dict(sessions=sessions, start_hour=start_hour, duration=duration, days=2)
    doc["start_date"] = start_date
    return world_from_dict(doc)


def test_lot_over_days_is_deterministic_and_a_day_does_not_depend_on_how_many(tmp_path):
    w = _lot("2026-06-04")
    simulate_days(w, tmp_path / "a", 3, seed=7)
    simulate_days(w, tmp_path / "b", 3, seed=7)
    simulate_days(w, tmp_path / "c", 2, seed=7)
    simulate_days(w, tmp_path / "d", 3, seed=8)
    a, b, c, d = (_files(tmp_path / k) for k in "abcd")
    assert a == b
    assert {k: v for k, v in a.items() if not k.startswith("d03_") and k != "manifest.json"} == \
        {k: v for k, v in c.items() if k != "manifest.json"}
    assert a["d02_s01_1100.log"] != d["d02_s01_1100.log"]
    ma, md = (json.loads(x["manifest.json"]) for x in (a, d))
    assert ma["spots"]["occupancy"] != md["spots"]["occupancy"]


def test_weekends_have_fewer_cars_weekdays_vary_and_regulars_come_every_weekday(tmp_path):
    """A Thursday to a Monday at 11:00: weekend days hold fewer than a third of the weekday cars; the weekday
    arrival peaks differ; every regular's spot is taken on each weekday at 11:00."""
    w = _lot("2026-06-04")
    man = simulate_days(w, tmp_path, 5, seed=2)
    cars = {s["weekday"]: s["parked_cars"] for s in man["sessions"]}
    weekday = np.mean([cars[k] for k in ("Thu", "Fri", "Mon")])
    weekend = np.mean([cars[k] for k in ("Sat", "Sun")])
    assert weekend < weekday / 3, cars
    shifts = [d["arrival_shift_h"] for d in man["days"] if d["weekday"] not in ("Sat", "Sun")]
    assert len(set(shifts)) == 3 and all(abs(x) <= 1.0 for x in shifts)
    regs = man["parking_regulars"]
    assert len(regs) == 12
    for s, d in zip(man["sessions"], man["days"]):
        if d["weekday"] in ("Sat", "Sun"):
            assert d["regulars"] == []
        else:
            assert set(regs) <= set(s["occupied_spots"]), (d["weekday"], regs, s["occupied_spots"])
    # a regular's car is the same car every weekday (same size), parked at a slightly different pose
    by_spot = [c for c in man["cars"] if c["spot"] == regs[0] and c["day"] in (1, 2, 5)]
    sizes = {tuple(c["size"]) for c in by_spot}
    assert len(by_spot) >= 3 and len(sizes) == 1


# the line reported is that of the mapping holding the field (the present mapping starts on line 10, its
# dates on line 12; the document on line 1)
BAD = [
    ("      sat: [[\"09:00\", \"10:00\"]]", "      saturday: [[\"09:00\", \"10:00\"]]",
     ["unknown key 'saturday'", "semi_static[0] (crate).present.saturday"], 10),
    ("      weekdays: [[\"08:00\", \"17:00\"]]", "      weekdays: [[\"08:00\", \"26:00\"]]",
     ["within 00:00 and 24:00", "semi_static[0] (crate).present.weekdays[0]"], 10),
    ('      dates: {"2026-06-08": []}', '      dates: {"2026-13-08": []}',
     ["expected a date 'YYYY-MM-DD'", "present.dates"], 12),
    ('      dates: {"2026-06-08": []}', '      dates: {"2026-06-08": [["10:00", "09:00"]]}',
     ["ends before it starts", "present.dates.2026-06-08[0]"], 12),
    ('start_date: "2026-06-05"', 'start_date: "June 5"', ["expected a date", "start_date"], 1),
    ("      sat: [[\"09:00\", \"10:00\"]]", "      sat: \"09:00\"",
     ["expected a list of [t0, t1] intervals", "present.sat"], 10),
]


@pytest.mark.parametrize("old,new,words,line", BAD)
def test_bad_per_day_schedule_is_one_line_naming_file_line_and_field(tmp_path, capsys, old, new, words, line):
    assert old in WORLD
    p = tmp_path / "w.yaml"
    p.write_text(WORLD.replace(old, new, 1))
    with pytest.raises(InputError) as ei:
        load_world(p)
    assert ei.value.line == line, (ei.value.line, str(ei.value))
    rc = main(["simulate", "world", str(p), "--days", "3", "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"dyngrid: error: {p}:{ei.value.line}: ")
    for w_ in words:
        assert w_ in lines[0], lines[0]
    assert not (tmp_path / "out" / "manifest.json").exists()


def test_days_option_is_checked(tmp_path, capsys):
    assert main(["simulate", "parking-lot", "--days", "0", "--out", str(tmp_path / "o"), "--quiet"]) == 1
    assert "--days" in capsys.readouterr().err


def test_parking_days_section_is_validated():
    doc = parking_lot_dict(days=2)
    doc["parking"]["days"]["regulars"] = 500
    with pytest.raises(InputError, match="parking.days.regulars"):
        world_from_dict(doc)
    doc["parking"]["days"] = {"regularz": 3}
    with pytest.raises(InputError, match="unknown key 'regularz'"):
        world_from_dict(doc)
