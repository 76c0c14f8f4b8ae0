"""``dyngrid`` entry point.

Each subcommand lives in its own module ``dyngrid.cli.cmd_<name>`` exposing

* ``add_parser(subparsers)`` — registers the subcommand and its options (must import nothing heavy), and
* ``run(args) -> int`` — does the work; heavy imports (numba kernels) happen inside ``run``.

so ``dyngrid --help`` never waits for numba.  User mistakes raise :class:`dyngrid.errors.DyngridError`
(or ``FileNotFoundError``/``PermissionError``); they are printed as one line ``dyngrid: error: ...`` with exit
status 1, never a traceback.  Set ``DYNGRID_DEBUG=1`` to see the traceback anyway.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys

_NEGATIVE = re.compile(r"^-(?:\d|\.\d)")

#: Subcommand modules, in the order ``--help`` lists them.  Add one line per new command.
COMMANDS = [
    "dyngrid.cli.cmd_demo",
    "dyngrid.cli.cmd_map",
    "dyngrid.cli.cmd_convert",
    "dyngrid.cli.cmd_localize",
    "dyngrid.cli.cmd_bench",
    "dyngrid.cli.cmd_evaluate",
    "dyngrid.cli.cmd_simulate", "dyngrid.cli.cmd_sessions", "dyngrid.cli.cmd_show",
    "dyngrid.cli.cmd_slam",
    "dyngrid.cli.cmd_learn",
    "dyngrid.cli.cmd_experiment",
]


def build_parser() -> argparse.ArgumentParser:
    from dyngrid import __version__

    parser = argparse.ArgumentParser(
        prog="dyngrid",
        description="Lifelong 2D-laser localization in changing environments "
                    "(dynamic occupancy grids, RBPF-HMM, MCL baselines, mapping, SLAM, benchmarks).")
    parser.add_argument("--version", action="version", version=f"dyngrid {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as err:  # a command still being written must not break the others
            if err.name == name:
                continue
            raise
        mod.add_parser(sub)
    return parser


def _join_negative_values(argv: list[str]) -> list[str]:
    """``--alphas -1,0.2,0.2,0.2`` as ``--alphas=-1,0.2,0.2,0.2``: argparse takes a value that starts with ``-``
    and is not a plain negative number for an option, and refuses it; no dyngrid option starts with a digit."""
    out = []
    for tok in argv:
        if (out and out[-1].startswith("--") and "=" not in out[-1] and _NEGATIVE.match(tok)):
            out[-1] = f"{out[-1]}={tok}"
        else:
            out.append(tok)
    return out


def main(argv: list[str] | None = None) -> int:
    from dyngrid.errors import DyngridError

    parser = build_parser()
    argv = _join_negative_values(list(sys.argv[1:] if argv is None else argv))
    args = parser.parse_args(argv)
    args.argv = argv  # the command line as given (experiments record it with their results)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("dyngrid: interrupted", file=sys.stderr)
        return 130
    except (DyngridError, FileNotFoundError, PermissionError, IsADirectoryError) as err:
        if os.environ.get("DYNGRID_DEBUG"):
            raise
        msg = str(err)
        if isinstance(err, OSError) and err.filename is not None:
            msg = f"{err.filename}: {err.strerror}"
        print(f"dyngrid: error: {msg}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
