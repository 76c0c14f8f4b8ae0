"""``dyngrid show MAP.yaml... --out FIG.png``: maps side by side (or a dynamic map ``.npz``)."""

from __future__ import annotations


def add_parser(subparsers):
    p = subparsers.add_parser(
        "show", help="draw maps side by side into a PNG",
        description="Draw map_server maps side by side (like the top row of Fig. 6 of Tipaldi et al. 2013). "
                    "A manifest.json or a simulator output directory stands for all its session maps; a "
                    ".npz dynamic map is drawn by dyngrid.hmm.plot.show_dynamic.")
    p.add_argument("inputs", nargs="+", help="map YAMLs, manifest.json, output directories or one .npz")
    p.add_argument("--out", required=True, help="PNG file")
    p.add_argument("--columns", type=int, default=None, help="maps per row (default up to 6)")
    p.add_argument("--titles", nargs="+", default=None, help="one title per map")
    p.add_argument("--routes", action="store_true", help="draw the robot's route of each simulated session")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from pathlib import Path

    from dyngrid.errors import OptionError
    from dyngrid.io.mapserver import map_inputs
    from dyngrid.io.outputs import PNG, Output, check_outputs

    ins = []
    for a in args.inputs:
        if a.endswith((".yaml", ".yml")):
            ins += map_inputs("INPUT", a)
        else:
            ins.append(("INPUT", a))
            d = Path(a).parent if Path(a).name == "manifest.json" else Path(a)
            if d.is_dir():  # a simulator directory: its session maps and their images
                ins += [("INPUT", q) for q in sorted(d.glob("*.pgm")) + sorted(d.glob("*.yaml"))]
    check_outputs([Output("--out", args.out, PNG)], ins)
    npz = [a for a in args.inputs if a.endswith(".npz")]
    if npz:
        if len(args.inputs) != 1:
            raise OptionError("a .npz dynamic map is shown on its own")
        try:
            from dyngrid.hmm.plot import show_dynamic
        except ImportError as err:
            raise OptionError(f"cannot draw a dynamic map: dyngrid.hmm.plot is not available ({err})") from None

        show_dynamic(npz[0], args.out)
    else:
        if args.columns is not None and args.columns < 1:
            raise OptionError("--columns must be >= 1")
        from dyngrid.sim.show import show_maps

        show_maps(args.inputs, args.out, titles=args.titles, columns=args.columns, routes=args.routes)
    print(f"wrote {args.out}")
    return 0
