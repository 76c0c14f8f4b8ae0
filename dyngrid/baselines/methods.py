"""Factories of the baselines for the method registry (:mod:`dyngrid.methods`): ``mcl-tm`` and
``experience`` (same factory signature as ``mcl``).  Options (``options`` dict):

``mcl-tm``
    ``tm``: :class:`~dyngrid.baselines.temporary.TemporaryMapConfig` fields, ``sensor`` as for ``mcl``.
``experience``
    ``experiences``: a directory of map_server maps (one per earlier session) or a list of map paths; one MCL
    per experience, each with its own random stream split from the run's generator.
"""

from __future__ import annotations

from pathlib import Path

from dyngrid.errors import InputError, OptionError
from dyngrid.pf.methods import default_sensor


def tm_factory(gridmap, laser, *, angles, config, motion, rng, sensor=None, options=None):
    from dyngrid.baselines.temporary import TemporaryMapConfig, TemporaryMapMCL

    options = dict(options or {})
    sopts = options.get("sensor")
    static = sensor if sensor is not None else default_sensor(gridmap, laser, sopts)

    def factory(m):
        return static if m is gridmap else default_sensor(m, laser, sopts)

    max_range = float((sopts or {}).get("max_range", laser.max_range))
    return TemporaryMapMCL(gridmap, factory, angles, max_range, laser.offset, motion=motion, config=config,
                           tm=TemporaryMapConfig(**dict(options.get("tm") or {})), rng=rng)


def experience_maps(spec) -> list[Path]:
    """Map YAML paths of an ``experiences`` option (directory or list)."""
    if isinstance(spec, (str, Path)):
        d = Path(spec)
        if not d.is_dir():
            raise InputError("not a directory of experience maps", d, field="experiences")
        paths = sorted(d.glob("*.yaml")) + sorted(d.glob("*.yml"))
        if not paths:
            raise InputError("no map_server maps (*.yaml) in the experiences directory", d, field="experiences")
        return paths
    return [Path(p) for p in spec]


def experience_factory(gridmap, laser, *, angles, config, motion, rng, sensor=None, options=None):
    from dyngrid.baselines.experience import ExperienceLocalizer
    from dyngrid.io.mapserver import load_map
    from dyngrid.pf.mcl import MCL

    options = dict(options or {})
    spec = options.get("experiences")
    if spec is None:
        raise OptionError("experience needs --experiences DIR (one map per earlier session)")
    paths = experience_maps(spec)
    maps = [load_map(p) for p in paths]
    rngs = rng.spawn(len(maps))
    locs = [MCL(m, default_sensor(m, laser, options.get("sensor")), angles, laser.offset, motion=motion,
                config=config, rng=r) for m, r in zip(maps, rngs)]
    return ExperienceLocalizer(locs, names=[p.stem for p in paths])
