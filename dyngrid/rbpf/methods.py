"""The factory of ``rbpf-hmm`` for the method registry (:mod:`dyngrid.methods`; same factory signature as
``mcl``).  Options (``options`` dict):

``rbpf-hmm``
    ``dynamic``: a :class:`~dyngrid.hmm.dynamic_grid.DynamicGrid` or the path of its ``.npz`` (required; its
    grid must be the map's), ``rbpf``: :class:`~dyngrid.rbpf.filter.RBPFConfig` fields, ``sensor``: ``sigma_hit``
    and ``d_c`` of the Blake–Zisserman function, ``initial`` / ``t_initial``: the dynamic cells' belief (H, W)
    at a time [s] (:class:`~dyngrid.rbpf.filter.SharedBelief`; with ``rbpf={"prior": "learned"}`` and no
    ``initial``, the grid's ``occupancy`` at its ``last_time``), ``stationary``: the belief (H, W) unobserved
    dynamic cells relax to (default the grid's stationary occupancy; the dynamic cells stay the grid's),
    ``static_map``: the map of the empty place (GridMap or YAML path; needed by
    ``rbpf={"static_source": "place"}``, on the map's grid).  The map is the prior m0 (the paper: the MCL-S map).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dyngrid.errors import InputError, OptionError


def _check_grid(dg, gridmap, source, what: str = "dynamic grid") -> None:
    """``dg`` (a dynamic grid, or the map of the empty place: ``what``) must lie on ``gridmap``'s grid."""
    if dg.shape != gridmap.shape:
        raise InputError(f"{what} is {dg.shape[0]} x {dg.shape[1]} cells, the map {gridmap.shape[0]} x "
                         f"{gridmap.shape[1]} ({gridmap.source}); it must lie on this map's grid", source,
                         field="shape")
    if abs(dg.resolution - gridmap.resolution) > 1e-9:
        raise InputError(f"{what} resolution {dg.resolution} m, the map's {gridmap.resolution} m", source,
                         field="resolution")
    if max(abs(dg.origin[0] - gridmap.origin[0]), abs(dg.origin[1] - gridmap.origin[1])) > 1e-6:
        raise InputError(f"{what} origin {tuple(dg.origin[:2])}, the map's {gridmap.origin[:2]}", source,
                         field="origin")


def rbpf_factory(gridmap, laser, *, angles, config, motion, rng, sensor=None, options=None):
    from dyngrid.rbpf.filter import RBPFConfig, RBPFHMM, SharedBelief

    options = dict(options or {})
    dg = options.get("dynamic")
    if dg is None:
        raise OptionError("rbpf-hmm needs a dynamic grid: --dynamic DYN.npz (learn one with 'dyngrid learn')")
    source = None
    if isinstance(dg, (str, Path)):
        from dyngrid.hmm.dynamic_grid import load_dynamic

        source = str(dg)
        dg = load_dynamic(dg)
    _check_grid(dg, gridmap, source or getattr(dg, "source", None))
    s = dict(options.get("sensor") or {})
    rb = dict(options.get("rbpf") or {})
    # the beam-model options the MCL baselines read, under RBPFConfig's names (explicit rbpf options win)
    for sensor_key, rb_key in (("sigma_hit", "sigma"), ("d_c", "d_c"), ("max_range_policy", "max_range_policy")):
        if sensor_key in s:
            rb.setdefault(rb_key, s[sensor_key])
    cfg = RBPFConfig(**rb)
    initial, t_initial = options.get("initial"), options.get("t_initial")
    if cfg.prior == "learned" and initial is None:  # the grid's belief at the end of its data, moved forward
        initial, t_initial = dg.occupancy, float(dg.last_time)
    place = options.get("static_map") if cfg.static_source == "place" else None  # read only when used
    if isinstance(place, (str, Path)):
        from dyngrid.io.mapserver import load_map

        place = load_map(place)
    if place is not None:
        _check_grid(place, gridmap, place.source, "map of the empty place")
    stationary = options.get("stationary")  # the belief cells relax to, default the grid's stationary one
    if stationary is not None and np.shape(stationary) != tuple(gridmap.shape):
        raise OptionError(f"stationary belief has shape {np.shape(stationary)}, the map {gridmap.shape}")
    shared = SharedBelief(gridmap, dg.entry_rate, dg.exit_rate, dg.stationary if stationary is None else stationary,
                          config=cfg, source=source, dynamic=cfg.dynamic_cells(dg, place), initial=initial,
                          t_initial=t_initial, static_prob=cfg.static_prob(dg, place))
    max_range = float(s.get("max_range", laser.max_range))
    return RBPFHMM(shared, angles, max_range, laser.offset, motion=motion, config=config, rbpf=cfg, rng=rng)
