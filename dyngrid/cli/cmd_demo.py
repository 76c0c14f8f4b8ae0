"""``dyngrid demo``: the main job on the built-in default scenario, end to end, in a few minutes.

1. simulate a reduced parking-lot day (6 sessions of 60 s, every 2 h from 7:00);
2. build the MCL-S map (all sessions as one run) and the dynamic grid learned on every session but the
   midday one (leave one out);
3. track the midday session with MCL-GT, MCL-S, MCL-TM and RBPF-HMM (same seeds, 500 particles) through the
   experiments harness, and print the failure / error table;
4. run RBPF-HMM once more and write its up-to-date map (YAML + PGM + PNG) beside the ground truth and the
   prior map, and the trajectories.
"""

from __future__ import annotations

HELP = "run the built-in default scenario: a reduced parking-lot day, MCL baselines vs RBPF-HMM"


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("demo", help=HELP, description=__doc__.split("\n\n", 1)[1].strip(),
                              formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    p.add_argument("--out", default="demo-out", help="output directory (default demo-out)")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulated day and the runs (default 0)")
    p.add_argument("--runs", type=int, default=3, help="tracking runs per method (default 3)")
    p.add_argument("--particles", type=int, default=500, help="particles (default 500)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: number of cores)")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from dyngrid.cli.options import integer, seed
    from dyngrid.errors import OptionError
    from dyngrid.experiments.lock import results_lock
    from dyngrid.io.outputs import Output, check_outputs
    from dyngrid.limits import MAX_PARTICLES

    if args.runs < 1 or args.particles < 10:
        raise OptionError("--runs must be >= 1 and --particles >= 10")
    integer(args.particles, "--particles", 10, MAX_PARTICLES, " (dyngrid.limits.MAX_PARTICLES)")
    integer(args.workers, "--workers", 1)
    seed(args.seed)
    check_outputs([Output("--out", args.out, kind="dir")])
    with results_lock(Path(args.out) / "results"):  # one writer per results directory
        return _run(args)


def _run(args) -> int:
    import time
    from pathlib import Path

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()

    # 1. the day -------------------------------------------------------------------------------------------
    from dyngrid.sim.day import simulate_day
    from dyngrid.sim.parking import parking_lot_dict
    from dyngrid.sim.world import world_from_dict

    day_dir = out / "day"
    if not (day_dir / "manifest.json").exists():
        print("1/4 simulating a reduced parking-lot day: 6 sessions of 60 s, 7:00 to 17:00 ...", flush=True)
        world = world_from_dict(parking_lot_dict(6, 7.0, 60.0, 30.0, every=2.0), None)
        simulate_day(world, day_dir, seed=args.seed)
    else:
        print(f"1/4 reusing the simulated day in {day_dir}", flush=True)
    import json

    man = json.loads((day_dir / "manifest.json").read_text())
    names = [s["name"] for s in man["sessions"]]
    test = names[len(names) // 2]
    print("   cars per session: " + ", ".join(f"{s['start']} {s['parked_cars']}" for s in man["sessions"]))

    # 2.-3. maps, dynamic grid, tracking runs --------------------------------------------------------------
    from dyngrid.experiments.plan import plan_experiment, run_experiment
    from dyngrid.experiments.report import write_report

    print(f"2/4 MCL-S map and the dynamic grid learned without {test} (EM) ...", flush=True)
    res = out / "results"
    plan = plan_experiment("tracking", day_dir, res,
                           overrides={"sessions": (test,), "runs": args.runs, "particles_tracking": args.particles,
                                      "methods": ("mcl-gt", "mcl-s", "mcl-tm", "rbpf-hmm"),
                                      "base_seed": args.seed},
                           progress=lambda msg: print("   " + msg, flush=True))
    print(f"3/4 tracking {test}: {args.runs} runs x 4 methods, {args.particles} particles ...", flush=True)
    run_experiment(plan, workers=args.workers, progress=True, command=["dyngrid", "demo", "--out", str(out)])
    report = write_report(res)
    _print_table(res / "tracking" / "runs.csv")

    # 4. one RBPF-HMM run with its up-to-date map ------------------------------------------------------------
    print("4/4 RBPF-HMM once more, writing its up-to-date map and the trajectories ...", flush=True)
    pics = _map_pictures(plan.day, test, out, args)
    print(f"\nwrote {report}, {', '.join(str(p) for p in pics)}")
    print(f"demo finished in {time.perf_counter() - t_all:.0f} s")
    return 0


def _print_table(csv_path) -> None:
    from dyngrid.experiments.execute import read_rows

    rows = read_rows(csv_path)
    names = {"mcl-gt": "MCL-GT", "mcl-s": "MCL-S", "mcl-tm": "MCL-TM", "rbpf-hmm": "RBPF-HMM"}
    print(f"\n   {'method':9s} {'runs':>4s} {'failure':>8s} {'mean error [m]':>15s} {'update [ms]':>12s}")
    for m, label in names.items():
        r = [x for x in rows if x["method"] == m]
        if not r:
            continue
        fail = sum(1 for x in r if x["failure"]) / len(r)
        err = [x["error_m"] for x in r if x["error_m"] is not None]
        ms = [x["update_ms_median"] for x in r if x["update_ms_median"] is not None]
        e = f"{sum(err) / len(err):.3f}" if err else "-"
        t = f"{sorted(ms)[len(ms) // 2]:.1f}" if ms else "-"
        print(f"   {label:9s} {len(r):4d} {fail:8.0%} {e:>15s} {t:>12s}")


def _map_pictures(day, test: str, out, args) -> list:
    import numpy as np

    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.mapserver import load_map, save_map
    from dyngrid.methods import make_localizer
    from dyngrid.options import filter_options, method_options
    from dyngrid.pf.runner import run_localizer

    sess = day.session(test)
    log = read_scanlog(sess.log)
    prior = load_map(day.mcl_s_map)
    gt = load_map(day.gt_map(test))
    config, motion = filter_options("rbpf-hmm", {"particles": args.particles})
    rb = make_localizer("rbpf-hmm", prior, log.laser, angles=log.laser.angles, config=config, motion=motion,
                        rng=np.random.default_rng(args.seed),
                        options=method_options("rbpf-hmm", {"dynamic": day.dynamic_grid(test)}))
    res = run_localizer(rb, log, mode="tracking", init_pose=log.true_pose[0], reference=log.true_pose)
    current = rb.current_map("mean")
    save_map(current, out / "rbpf_current_map.yaml")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 5.6), constrained_layout=True)
    for ax, (g, title) in zip(axes, ((gt, f"ground truth {test}"), (prior, "prior m0 (MCL-S map)"),
                                     (current, "RBPF-HMM up-to-date map"))):
        ax.imshow(1.0 - np.nan_to_num(g.prob, nan=0.5), cmap="gray", origin="lower", extent=g.extent,
                  vmin=0, vmax=1)
        ax.set_title(title)
        ax.set_xticks([])
        ax.set_yticks([])
    # what the filter changed against its prior: new obstacles red, vanished ones blue
    from dyngrid.rbpf.plot import GONE_COLOUR, NEW_COLOUR, change_overlay

    over = change_overlay(current, prior)
    axes[2].imshow(over, origin="lower", extent=current.extent, interpolation="nearest")
    axes[2].plot(log.true_pose[:, 0], log.true_pose[:, 1], "g-", lw=1, label="true path")
    axes[2].plot(res.poses[:, 0], res.poses[:, 1], "k--", lw=1, label="RBPF-HMM estimate")
    axes[2].plot([], [], "s", color=NEW_COLOUR, label="occupied now, not in the prior")
    axes[2].plot([], [], "s", color=GONE_COLOUR, label="in the prior, free now")
    axes[2].legend(loc="lower right", fontsize=7)
    png = out / "rbpf_current_map.png"
    from dyngrid.io.outputs import save_figure

    save_figure(fig, png, dpi=110)
    plt.close(fig)
    st = res.stats
    print(f"   RBPF-HMM: RMSE {st.get('rmse_m', float('nan')):.3f} m, {rb.local_map_stats()['local_map_cells_mean']:.0f}"
          f" local-map cells per particle, update median {st['update_ms_median']:.1f} ms")
    return [out / "rbpf_current_map.yaml", png]
