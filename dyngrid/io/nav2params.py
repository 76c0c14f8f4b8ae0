"""Nav2 AMCL parameter files (``nav2_params.yaml``), read and checked key by key with their line numbers.

A ROS 2 parameter file holds one mapping per node, ``NODE: ros__parameters: {key: value}``; Nav2's
``nav2_params.yaml`` has one for every Nav2 node.  :func:`read_nav2_params` finds the AMCL node's section:

* ``amcl:``, ``/amcl:`` or a namespaced ``/robot1/amcl:`` (also nested, ``robot1: amcl:``), as Nav2's launch
  files and ``ros2 param dump`` write them;
* ``/**:`` (parameters for every node), merged under AMCL's own section, whose keys win;
* a bare ``ros__parameters:`` at the top.

Every key is checked against the parameters Nav2's AMCL declares (``nav2_amcl/src/amcl_node.cpp``): its type
(``double`` takes an integer too; ``int``, ``bool`` and ``string`` must be what they say), its range, and for
the model names their allowed values.  ``initial_pose`` may be a mapping (``x``, ``y``, ``z``, ``yaw``) or
dotted keys (``initial_pose.x``).  A key AMCL does not declare, a duplicate key, or a bad value is an
:class:`~dyngrid.errors.InputError` naming the file, the line and the key.  Keys that belong to AMCL's life as
a ROS node (frames it publishes, the map topic, beam skipping, ...) are recognised and listed in
:data:`IGNORED` with the reason dyngrid has no use for them.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path

from dyngrid.errors import InputError

#: Nav2 AMCL's models, by the names its ``robot_model_type`` takes (plugin names and the older short ones).
ROBOT_MODELS = {"nav2_amcl::DifferentialMotionModel": "differential", "differential": "differential",
                "nav2_amcl::OmniMotionModel": "omnidirectional", "omnidirectional": "omnidirectional"}
LASER_MODELS = ("beam", "likelihood_field", "likelihood_field_prob")

_NONNEG = (0.0, None, False)   # lo, hi, lo is open
_POS = (0.0, None, True)
_ANY = (None, None, False)
_UNIT = (0.0, 1.0, False)
_OPEN_UNIT = (0.0, 1.0, True)

#: The parameters dyngrid reads: name → (Nav2 type, (lo, hi, lo open) for numbers or allowed strings).
KEYS: dict[str, tuple] = {
    **{f"alpha{i}": ("double", _NONNEG) for i in range(1, 6)},
    "robot_model_type": ("string", tuple(ROBOT_MODELS)),
    "laser_model_type": ("string", LASER_MODELS),
    "max_beams": ("int", (1, None, False)),
    "z_hit": ("double", _NONNEG), "z_short": ("double", _NONNEG), "z_max": ("double", _NONNEG),
    "z_rand": ("double", _NONNEG),
    "sigma_hit": ("double", _POS), "lambda_short": ("double", _POS),
    "laser_likelihood_max_dist": ("double", _POS),
    "laser_min_range": ("double", _ANY), "laser_max_range": ("double", _ANY),
    "min_particles": ("int", (1, None, False)), "max_particles": ("int", (1, None, False)),
    "pf_err": ("double", _OPEN_UNIT), "pf_z": ("double", _OPEN_UNIT),
    "update_min_d": ("double", _NONNEG), "update_min_a": ("double", _NONNEG),
    "resample_interval": ("int", (1, None, False)),
    "recovery_alpha_slow": ("double", _UNIT), "recovery_alpha_fast": ("double", _UNIT),
    "base_frame_id": ("string", None), "odom_frame_id": ("string", None), "scan_topic": ("string", None),
    "set_initial_pose": ("bool", None),
    "initial_pose.x": ("double", _ANY), "initial_pose.y": ("double", _ANY), "initial_pose.z": ("double", _ANY),
    "initial_pose.yaw": ("double", _ANY),
}

_BEAMSKIP = "beam skipping (Nav2's likelihood_field_prob option) is not in dyngrid: every selected beam is used"
_NO_TF = "dyngrid publishes no transforms; its poses are written to --out in the map's frame"
#: Nav2 AMCL's other parameters, and the ROS node parameters a dumped file carries: name → why dyngrid ignores it.
IGNORED: dict[str, str] = {
    "beam_skip_distance": _BEAMSKIP, "beam_skip_error_threshold": _BEAMSKIP, "beam_skip_threshold": _BEAMSKIP,
    "do_beamskip": _BEAMSKIP,
    "global_frame_id": "the map's frame is that of --map MAP.yaml; dyngrid publishes no map → odom transform",
    "tf_broadcast": _NO_TF, "transform_tolerance": _NO_TF,
    "save_pose_rate": "dyngrid keeps no pose on a parameter server; the trajectory goes to --out",
    "map_topic": "the map comes from --map MAP.yaml, not from a topic",
    "first_map_only": "the map comes from --map MAP.yaml, once",
    "always_reset_initial_pose": "dyngrid runs once over a log; nothing resets it",
    "use_sim_time": "a log is replayed on its own stamps",
    "bond_heartbeat_period": "no lifecycle manager watches dyngrid",
    "start_type_description_service": "dyngrid is no ROS node",
    "qos_overrides": "dyngrid subscribes to no topic",
}

#: ROS 1 amcl's names of the same parameters, for the error message of a ROS 1 file.
ROS1_NAMES = {
    **{f"odom_alpha{i}": f"alpha{i}" for i in range(1, 6)}, "odom_model_type": "robot_model_type",
    "laser_z_hit": "z_hit", "laser_z_short": "z_short", "laser_z_max": "z_max", "laser_z_rand": "z_rand",
    "laser_sigma_hit": "sigma_hit", "laser_lambda_short": "lambda_short", "laser_max_beams": "max_beams",
    "kld_err": "pf_err", "kld_z": "pf_z", "initial_pose_x": "initial_pose.x", "initial_pose_y": "initial_pose.y",
    "initial_pose_a": "initial_pose.yaw", "use_map_topic": "map_topic",
}


@dataclass(frozen=True)
class Entry:
    """One parameter of the file: its value and 1-based line."""

    value: object
    line: int


@dataclass
class Nav2Params:
    """The AMCL section of a Nav2 parameter file (see the module docstring).

    ``values``: the keys dyngrid reads (:data:`KEYS`); ``ignored``: the recognised others (:data:`IGNORED`);
    ``node``: the section's name (``amcl``, ``/robot1/amcl``, ``/**`` ...); ``namespace``: the node's namespace
    (``""`` or ``/robot1``), against which relative topic names resolve.
    """

    path: str
    node: str
    namespace: str = ""
    values: dict = field(default_factory=dict)
    ignored: dict = field(default_factory=dict)

    def get(self, key, default=None):
        e = self.values.get(key)
        return default if e is None else e.value

    def line(self, key) -> int | None:
        e = self.values.get(key) or self.ignored.get(key)
        return None if e is None else e.line

    def topic(self, name: str) -> str:
        """A topic name as the node resolves it: ``scan`` → ``/scan`` (``/robot1/scan`` in namespace robot1)."""
        if name.startswith("/"):
            return name
        if name.startswith("~/"):
            return f"{self.namespace}/amcl/{name[2:]}"
        return f"{self.namespace}/{name}"


def _load(path: Path):
    """The YAML node tree of ``path`` and a loader to construct its scalars (PyYAML's composer keeps marks)."""
    import yaml

    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise InputError("not a text file", path) from None
    loader = yaml.SafeLoader(text)
    try:
        root = loader.get_single_node()
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        raise InputError(f"not valid YAML: {err.problem or err}", path,
                         line=None if mark is None else mark.line + 1) from None
    except yaml.YAMLError as err:
        raise InputError(f"not valid YAML: {err}", path) from None
    return root, loader


def _items(node, path):
    """``(key, key_node, value_node)`` of a YAML mapping node; duplicate keys are an error."""
    import yaml

    seen: dict[str, int] = {}
    for k, v in node.value:
        if not isinstance(k, yaml.ScalarNode):
            raise InputError("a key must be a plain name", path, line=k.start_mark.line + 1)
        key = str(k.value)
        line = k.start_mark.line + 1
        if key in seen:
            raise InputError(f"given twice (also on line {seen[key]})", path, line=line, field=key)
        seen[key] = line
        yield key, k, v


def _sections(node, path, prefix=()):
    """Every ``NODE: ros__parameters:`` of the file: ``(name parts, ros__parameters node, its line)``."""
    import yaml

    if not isinstance(node, yaml.MappingNode):
        return
    for key, k, v in _items(node, path):
        if key == "ros__parameters":
            yield prefix, v, k.start_mark.line + 1
        else:
            yield from _sections(v, path, prefix + tuple(p for p in key.split("/") if p))


def _find_section(root, path):
    import yaml

    if root is None:
        raise InputError("empty file; a Nav2 parameter file has amcl: ros__parameters: ...", path)
    if not isinstance(root, yaml.MappingNode):
        raise InputError("not a ROS 2 parameter file (the top level is not a mapping)", path,
                         line=root.start_mark.line + 1)
    found = list(_sections(root, path))
    amcl = [s for s in found if s[0] and s[0][-1] == "amcl"]
    wild = [s for s in found if s[0] in ((), ("**",))]
    if len(amcl) > 1:
        names = ", ".join("/" + "/".join(s[0]) for s in amcl)
        raise InputError(f"several AMCL sections ({names}); dyngrid reads one robot's: give a file with one", path,
                         line=amcl[1][2])
    if not amcl and not wild:
        others = sorted({"/" + "/".join(s[0]) for s in found})
        raise InputError("no amcl: ros__parameters: section" + (f" (the file has {', '.join(others)})"
                                                                 if others else ""), path)
    return amcl[0] if amcl else None, wild


def _check(key, value, line, path):
    """``value`` as Nav2 types ``key`` (an InputError naming the key otherwise)."""
    kind, rule = KEYS[key]
    what = {"double": "a number", "int": "an integer", "bool": "true or false", "string": "a string"}[kind]
    bad = InputError(f"must be {what} (Nav2 declares it {kind}), got {value!r}", path, line=line, field=key)
    if kind == "bool":
        if not isinstance(value, bool):
            raise bad
        return value
    if kind == "string":
        if not isinstance(value, str) or value == "":
            raise bad
        if isinstance(rule, tuple) and value not in rule:
            raise InputError(f"must be one of {', '.join(rule)}, got {value!r}", path, line=line, field=key)
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (kind == "int" and isinstance(value, float)):
        raise bad
    if kind == "double":
        value = float(value)
        if not math.isfinite(value):
            raise InputError(f"must be a finite number, got {value!r}", path, line=line, field=key)
    lo, hi, open_lo = rule
    if lo is not None and (value <= lo if open_lo else value < lo):
        raise InputError(f"must be {'>' if open_lo else '>='} {lo:g}, got {value!r}", path, line=line, field=key)
    if hi is not None and (value >= hi if rule is _OPEN_UNIT else value > hi):
        raise InputError(f"must be {'<' if rule is _OPEN_UNIT else '<='} {hi:g}, got {value!r}", path, line=line,
                         field=key)
    return value


def _unknown(key, line, path):
    if key in ROS1_NAMES:
        hint = f"ROS 1 amcl's name; Nav2 calls it {ROS1_NAMES[key]}"
    else:
        close = difflib.get_close_matches(key, [*KEYS, *IGNORED, "initial_pose"], n=1, cutoff=0.75)
        hint = f"did you mean {close[0]}?" if close else "see docs/real-logs.md, Coming from Nav2"
    return InputError(f"not a parameter of Nav2's AMCL ({hint})", path, line=line, field=key)


def _read_section(node, path, out: Nav2Params, loader) -> None:
    import yaml

    if not isinstance(node, yaml.MappingNode):
        raise InputError("ros__parameters must be a mapping of parameters", path, line=node.start_mark.line + 1)
    for key, k, v in _items(node, path):
        line = k.start_mark.line + 1
        if key in IGNORED:
            out.ignored[key] = Entry(None if isinstance(v, yaml.MappingNode) else loader.construct_object(v),
                                     line)
            continue
        if key == "initial_pose":
            if not isinstance(v, yaml.MappingNode):
                raise InputError("must be a mapping of x, y, z, yaw", path, line=line, field=key)
            for sub, sk, sv in _items(v, path):
                name = f"initial_pose.{sub}"
                if name not in KEYS:
                    raise InputError("not a field of Nav2's initial_pose (x, y, z, yaw)", path,
                                     line=sk.start_mark.line + 1, field=name)
                _put(out, name, sv, sk.start_mark.line + 1, path, loader)
            continue
        if key not in KEYS:
            raise _unknown(key, line, path)
        _put(out, key, v, line, path, loader)


def _put(out, key, vnode, line, path, loader):
    import yaml

    if not isinstance(vnode, yaml.ScalarNode):
        raise InputError(f"must be a single value (Nav2 declares it {KEYS[key][0]})", path, line=line, field=key)
    if key in out.values and out.values[key].line != line:
        raise InputError(f"given twice (also on line {out.values[key].line})", path, line=line, field=key)
    out.values[key] = Entry(_check(key, loader.construct_object(vnode), line, path), line)


def read_nav2_params(path: str | Path) -> Nav2Params:
    """The AMCL parameters of the Nav2 parameter file ``path``, every key checked (module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise InputError("no such parameter file", path)
    root, loader = _load(path)
    try:
        amcl, wild = _find_section(root, path)
        node = "/" + "/".join(amcl[0]) if amcl else ("/**" if wild[0][0] else "ros__parameters")
        out = Nav2Params(path=str(path), node=node,
                         namespace="/" + "/".join(amcl[0][:-1]) if amcl and len(amcl[0]) > 1 else "")
        for _, sec, _line in wild:  # /** first: the node's own keys win
            _read_section(sec, path, out, loader)
        if amcl:
            wild_keys = dict(out.values)
            out.values.clear()
            _read_section(amcl[1], path, out, loader)
            for k, e in wild_keys.items():
                out.values.setdefault(k, e)
    finally:
        loader.dispose()
    _cross_check(out, path)
    return out


def _cross_check(p: Nav2Params, path) -> None:
    """Constraints between keys (each error names the later key's line)."""
    lo, hi = p.get("min_particles"), p.get("max_particles")
    if lo is not None and hi is not None and lo > hi:
        raise InputError(f"must be >= min_particles ({lo}, line {p.line('min_particles')}), got {hi}", path,
                         line=p.line("max_particles"), field="max_particles")
    slow, fast = p.get("recovery_alpha_slow"), p.get("recovery_alpha_fast")
    if slow is not None or fast is not None:
        s, f = slow or 0.0, fast or 0.0
        if (s, f) != (0.0, 0.0) and not (0.0 < s < f):
            key = "recovery_alpha_fast" if fast is not None else "recovery_alpha_slow"
            raise InputError(f"recovery needs 0 < recovery_alpha_slow < recovery_alpha_fast (or both 0 = off), got "
                             f"{s!r} and {f!r}", path, line=p.line(key), field=key)
