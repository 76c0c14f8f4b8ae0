"""Localization methods by name: the registry ``name → factory`` that ``dyngrid localize --method`` and the
experiment harness read.

It sits above the packages whose localizers it lists, so imports point one way: this module imports
:mod:`dyngrid.pf.methods` (MCL and its two static-map variants), :mod:`dyngrid.rbpf.methods` (RBPF-HMM) and
:mod:`dyngrid.baselines.methods` (MCL-TM, experience maps); none of them imports it.  Importing it loads no
numba kernel (the factories import their filters when called).

``mcl``, ``static-robust``, ``static-rejection``
    MCL with the Blake–Zisserman beam model (:mod:`dyngrid.pf.methods`); ``static-rejection`` weighs only
    the beams a per-scan rejection keeps.
``rbpf-hmm``
    The RBPF-HMM of Tipaldi et al. (2013) on a learned dynamic grid (:mod:`dyngrid.rbpf.methods`).
``mcl-tm``, ``experience``
    The baselines: MCL with a temporary map, and one MCL per earlier session's map
    (:mod:`dyngrid.baselines.methods`).

A factory has the signature ``factory(gridmap, laser, *, angles, config, motion, rng, sensor, options)`` and
returns an object with the :class:`~dyngrid.pf.mcl.MCL` interface (docs/algorithms.md §6); its ``options`` are
the ``factory_options()`` of the method's typed options (:mod:`dyngrid.options`), which
:func:`make_localizer` passes.
"""

from __future__ import annotations

from typing import Callable

from dyngrid.baselines.methods import experience_factory, tm_factory
from dyngrid.errors import OptionError
from dyngrid.pf.methods import mcl_factory, rejection_factory
from dyngrid.rbpf.methods import rbpf_factory

_REGISTRY: dict[str, Callable] = {}


def register_method(name: str, factory: Callable, *, replace: bool = False) -> None:
    """Add a method; ``replace=True`` to overwrite an existing name."""
    if name in _REGISTRY and not replace:
        raise OptionError(f"method {name!r} is already registered")
    _REGISTRY[name] = factory


def method_names() -> list[str]:
    """Registered method names, sorted."""
    return sorted(_REGISTRY)


def get_method(name: str) -> Callable:
    """The factory of ``name``; unknown names raise :class:`OptionError` listing the valid ones."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise OptionError(f"unknown method {name!r}; valid methods: {', '.join(method_names())}") from None


def make_localizer(name: str, gridmap, laser, *, angles, config, motion, rng, sensor=None, options=None):
    """Build the localizer registered as ``name`` (see the module docstring) with its typed ``options``
    (:func:`dyngrid.options.method_options`; None: the method's defaults).  ``sensor``, when given, is the
    scan model to use in place of the one the options describe."""
    factory = get_method(name)
    if sensor is None and options is not None:
        sensor = options.scan_model(gridmap, laser)
    return factory(gridmap, laser, angles=angles, config=config, motion=motion, rng=rng, sensor=sensor,
                   options=None if options is None else options.factory_options())


for _name, _factory in (("mcl", mcl_factory), ("static-robust", mcl_factory),
                        ("static-rejection", rejection_factory), ("rbpf-hmm", rbpf_factory),
                        ("mcl-tm", tm_factory), ("experience", experience_factory)):
    register_method(_name, _factory)
