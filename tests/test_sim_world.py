"""World files: strict validation with errors naming file, line and object; the example worlds load."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from dyngrid.errors import InputError
from dyngrid.sim.parking import parking_lot_dict
from dyngrid.sim.schema import Context, parse_time, strip_lines
from dyngrid.sim.world import load_world, world_from_dict

ROOT = Path(__file__).resolve().parents[1]

GOOD = """\
name: tiny
bounds: [0, 0, 10, 10]
static:
  - {name: wall, polygon: [[0, 0], [10, 0], [10, 0.2]]}
semi_static:
  - name: crate
    rectangle: {center: [5, 5], size: [1, 1]}
    present: [["08:00", "09:00"]]
dynamic:
  - {name: walker, circle: {radius: 0.2}, path: [[100, 1, 1], [110, 2, 2]]}
robot: {route: [[1, 1], [9, 1]]}
sessions: [{start: "08:30"}]
"""


def write(tmp_path, text):
    p = tmp_path / "w.yaml"
    p.write_text(text)
    return p


def test_good_world_loads(tmp_path):
    w = load_world(write(tmp_path, GOOD))
    assert [o.name for o in w.objects()] == ["wall", "crate", "walker"]
    assert w.semi_static[0].present_at(8.5 * 3600) and not w.semi_static[0].present_at(9 * 3600)
    assert w.sessions[0].start == 8.5 * 3600
    xy, yaw, pres = w.dynamic[0].state_at(np.array([99.0, 105.0, 111.0]))
    assert list(pres) == [False, True, False]
    np.testing.assert_allclose(xy[1], [1.5, 1.5])
    assert yaw[1] == pytest.approx(np.pi / 4)


@pytest.mark.parametrize("old,new,words,line", [
    ("robot: {route", "robot: {speeed: 1, route", ["unknown key 'speeed'", "robot.speeed"], 11),
    ("polygon: [[0, 0], [10, 0], [10, 0.2]]", "polygon: [[0, 0], [10, 0]]",
     ["at least 3 points", "static[0] (wall).polygon"], 4),
    ('present: [["08:00", "09:00"]]', 'present: [["09:00", "08:00"]]',
     ["ends before it starts", "semi_static[0] (crate).present[0]"], 6),
    ("[[100, 1, 1], [110, 2, 2]]", "[[100, 1, 1], [90, 2, 2]]", ["times must increase", "walker"], 10),
    ("{name: wall, polygon", "{name: wall, colour: red, polygon", ["unknown key 'colour'", "static[0]"], 4),
    ("bounds: [0, 0, 10, 10]", "bounds: [0, 0, -1, 10]", ["xmax > xmin", "bounds"], 1),
    ("radius: 0.2}", "radius: -0.2}", ["must be > 0", "walker"], 10),
    ('sessions: [{start: "08:30"}]', 'sessions: [{start: "25:99"}]', ["expected a time"], 12),
    ("{name: walker,", "{name: wall,", ["duplicate object name 'wall'"], 10),
])
def test_mistakes_name_file_line_and_object(tmp_path, old, new, words, line):
    assert old in GOOD
    p = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(InputError) as ei:
        load_world(p)
    msg = str(ei.value)
    assert msg.startswith(str(p))
    for w in words:
        assert w in msg, msg
    assert ei.value.line is not None and abs(ei.value.line - line) <= 1, (ei.value.line, msg)


def test_yaml_syntax_error_has_line(tmp_path):
    p = write(tmp_path, GOOD.replace("static:", "static: [", 1))
    with pytest.raises(InputError, match="YAML syntax error"):
        load_world(p)


def test_parse_time_forms():
    ctx = Context(None)
    assert parse_time("07:30", ctx, {}, "t") == 27000.0
    assert parse_time("07:30:15.5", ctx, {}, "t") == 27015.5
    assert parse_time(12, ctx, {}, "t") == 12.0
    for bad in ("7h", "07:61", True, None):
        with pytest.raises(InputError):
            parse_time(bad, ctx, {}, "t")


def test_example_worlds_load():
    w = load_world(ROOT / "maps" / "warehouse.yaml")
    assert len(w.sessions) == 3 and len(w.semi_static) == 5 and len(w.dynamic) == 2
    p = load_world(ROOT / "maps" / "parking_lot.yaml")
    assert len(p.parking["spots"]) == 72


def test_parking_lot_file_is_the_builtin_lot():
    doc = strip_lines(yaml.safe_load((ROOT / "maps" / "parking_lot.yaml").read_text()))
    assert doc == parking_lot_dict()


def test_parking_lot_layout_is_about_37_by_46_m_with_60_to_100_spots():
    w = world_from_dict(parking_lot_dict())
    spots = w.parking["spots"]
    assert 60 <= len(spots) <= 100
    np.testing.assert_allclose(spots[:, 2] - spots[:, 0], 2.5)
    np.testing.assert_allclose(spots[:, 3] - spots[:, 1], 5.0)
    assert spots[:, [0, 2]].min() >= w.bounds[0] and spots[:, [0, 2]].max() <= w.bounds[2]
    assert spots[:, [1, 3]].min() >= w.bounds[1] and spots[:, [1, 3]].max() <= w.bounds[3]
    assert 36 <= w.bounds[2] - w.bounds[0] <= 39 and 45 <= w.bounds[3] - w.bounds[1] <= 48
    # spots do not overlap each other (rectangles share edges at most)
    for i in range(len(spots)):
        a = spots[i]
        ov = ((np.minimum(a[2], spots[:, 2]) - np.maximum(a[0], spots[:, 0])) > 1e-9) & \
             ((np.minimum(a[3], spots[:, 3]) - np.maximum(a[1], spots[:, 1])) > 1e-9)
        assert ov.sum() == 1
    # lanes run between rows, clear of every spot
    for ln in w.parking["lanes"]:
        y = ln[0, 1]
        assert np.all((spots[:, 3] <= y - 2.0) | (spots[:, 1] >= y + 2.0))


def test_route_through_an_object_is_an_error(tmp_path):
    from dyngrid.sim.day import simulate_day

    text = GOOD.replace("robot: {route: [[1, 1], [9, 1]]}", "robot: {route: [[1, 1], [9, 1], [9, 9], [1, 9]]}")
    p = write(tmp_path, text.replace('sessions: [{start: "08:30"}]',
                                     'sessions: [{start: "07:00"}, {start: "08:30", route: [[1, 5], [9, 5]]}]'))
    w = load_world(p)
    with pytest.raises(InputError) as ei:
        simulate_day(w, tmp_path / "out")
    msg = str(ei.value)
    assert "crate" in msg and "s02" in msg and "sessions[1].route" in msg and str(p) in msg
