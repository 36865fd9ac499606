"""``camlidar simulate SCENARIO --seed N --out DIR [options]``."""

from __future__ import annotations

import argparse
import sys


def add_arguments(p: argparse.ArgumentParser) -> None:
    from camlidar.cli.options import seed_argument
    from camlidar.sim.registry import registered_scenarios

    sub = p.add_subparsers(dest="scenario", metavar="SCENARIO")
    for name, sc in registered_scenarios().items():
        sp = sub.add_parser(name, help=sc.summary, description=sc.summary)
        sp.add_argument("--seed", type=seed_argument, default=0, help="random seed (default 0)")
        sp.add_argument("--out", required=True, help="output folder (must not exist or be empty)")
        for opt in sc.options:
            flag = "--" + opt.name.replace("_", "-")
            if opt.type is bool:
                sp.add_argument(flag, dest=opt.name, action=argparse.BooleanOptionalAction,
                                default=opt.default, help=opt.help)
            else:
                sp.add_argument(flag, dest=opt.name, type=opt.type, default=opt.default,
                                help=f"{opt.help} (default {opt.default})")


def run(args: argparse.Namespace) -> int:
    from camlidar.io.dataset import write_dataset
    from camlidar.sim.registry import get_scenario

    if not getattr(args, "scenario", None):
        print("camlidar simulate: error: name a scenario (see camlidar simulate --help)",
              file=sys.stderr)
        return 1
    sc = get_scenario(args.scenario)
    options = {o.name: getattr(args, o.name) for o in sc.options}
    ds = sc.simulate(seed=args.seed, **options)
    meta = {"scenario": sc.name, "seed": args.seed, "options": options, **dict(ds.meta)}
    out = write_dataset(ds.kind, ds.observations, args.out, truth=ds.truth, meta=meta)
    print(f"wrote {ds.kind} dataset to {out}")
    return 0
