"""``camlidar demo [--quick]``: simulate each scenario, run every method on it, one table."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    from camlidar.cli.options import seed_argument

    p.add_argument("--quick", action="store_true", help="smaller scenarios, for a fast look")
    p.add_argument("--out", default="camlidar-demo", help="folder for results and overlays")
    p.add_argument("--seed", type=seed_argument, default=0, help="random seed (default 0)")
    p.add_argument("--method", action="append", default=[],
                   help="run only this method (repeatable)")


def run(args: argparse.Namespace) -> int:
    import sys
    import time
    from pathlib import Path

    from rich.console import Console
    from rich.table import Table

    from camlidar.errors import CalibrationError
    from camlidar.eval.errors import compare_results
    from camlidar.eval.overlay import draw_overlay, views_for
    from camlidar.io.calibration_file import save_result
    from camlidar.io.image_file import write_png
    from camlidar.methods.registry import registered_methods, resolve_config
    from camlidar.sim.registry import registered_scenarios

    # Off a terminal rich assumes 80 columns and would truncate the scenario names.
    console = Console() if sys.stdout.isatty() else Console(width=110)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    methods = registered_methods()
    if args.method:
        unknown = sorted(set(args.method) - set(methods))
        if unknown:
            raise CalibrationError(f"unknown method(s): {', '.join(unknown)}")
        methods = {k: v for k, v in methods.items() if k in args.method}
    table = Table(title="camlidar demo: simulated data, exact truth")
    for col in ("scenario", "method", "rotation error (deg)", "translation error (mm)",
                "time (s)"):
        table.add_column(col, justify="right")
    shown: list[str] = []  # methods with a result row
    for sc_name, sc in registered_scenarios().items():
        users = [m for m in methods.values() if m.scenario == sc_name]
        if args.method and not users:
            continue
        options = dict(sc.quick) if args.quick else {}
        with console.status(f"simulating {sc_name}"):
            ds = sc.simulate(seed=args.seed, **options)
        has_views = hasattr(ds.observations, "laser_views")
        if not users:
            table.add_row(sc_name, "(no method yet)", "-", "-", "-")
        for m in users:
            # demo_config is the demo's own setting of the method (its initial guess where the
            # method needs one, iteration caps); --quick shrinks the scenario, not the method.
            config = resolve_config(m, dict(m.demo_config))
            t0 = time.perf_counter()
            try:
                with console.status(f"{m.name} on {sc_name}"):
                    result = m.calibrate(ds.observations, config, None)
            except CalibrationError as exc:
                table.add_row(sc_name, m.name, "failed", str(exc)[:60],
                              f"{time.perf_counter() - t0:.2f}")
                continue
            dt = time.perf_counter() - t0
            errs = compare_results(result, ds.truth)
            rot = max(e.rotation_deg for e in errs)
            trans = max(e.translation_m for e in errs)
            save_result(result, out / f"{sc_name}-{m.name}.yaml")
            for v in (views_for(ds.observations, result) if has_views else [])[:1]:
                T = result.get(v.image.frame, v.sensor_frame).T
                write_png(out / f"{sc_name}-{m.name}.png", draw_overlay(v, T), bgr=True)
            table.add_row(sc_name, m.name, f"{rot:.4f}", f"{trans * 1000:.2f}", f"{dt:.2f}")
            shown.append(m.name)
        if not users:
            for v in (views_for(ds.observations, ds.truth) if has_views else [])[:1]:
                T = ds.truth.get(v.image.frame, v.sensor_frame).T
                write_png(out / f"{sc_name}-truth.png", draw_overlay(v, T), bgr=True)
    console.print(table)
    for m in methods.values():
        if m.demo_note and m.name in shown:
            console.print(f"{m.name}: {m.demo_note}")
    console.print(f"results and overlays in {out}/")
    return 0
