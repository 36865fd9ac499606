"""``camlidar methods``: the registered methods, one line each."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--verbose", "-v", action="store_true",
                   help="also list each method's options, their defaults and ranges")


def run(args: argparse.Namespace) -> int:
    from camlidar.methods.registry import registered_methods

    methods = registered_methods()
    if not methods:
        print("no methods registered")
    width = max((len(n) for n in methods), default=0)
    for name, m in methods.items():
        print(f"{name:<{width}}  {m.summary}  [data: {', '.join(m.observation_kinds)}]")
        if args.verbose:
            for key, value in m.defaults.items():
                # the range a value must lie in, which calibrate checks before any work
                rng = f"  in {m.ranges[key]}" if key in m.ranges else ""
                print(f"{'':<{width}}    {key} = {value!r}{rng}")
    return 0
