"""``camlidar report RESULT DATA -o report.html``: one self-contained HTML page."""

from __future__ import annotations

import argparse
import shlex
from typing import Any

from camlidar.cli.options import BAG_FLAGS, add_bag_arguments


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("result", help="result file (YAML)")
    p.add_argument("data", help="dataset folder or supported layout the result was made from")
    p.add_argument("-o", "--output", required=True, help="HTML file to write")
    p.add_argument("--init", help="initial guess (result schema), drawn as 'before' overlays")
    p.add_argument("--truth", help="ground truth (default: the dataset's truth.yaml, if any)")
    p.add_argument("--views", type=int, default=3, help="how many images to draw (default 3)")
    p.add_argument("--slice-width-cm", type=float, default=10.0,
                   help="cost slices: half width in translation (default 10 cm)")
    p.add_argument("--slice-width-deg", type=float, default=3.0,
                   help="cost slices: half width in rotation (default 3 deg)")
    p.add_argument("--slice-points", type=int, default=41,
                   help="cost slices: points per axis, odd; 0 skips the slices (default 41)")
    add_bag_arguments(p)


def _command(args: argparse.Namespace) -> str:
    """The command line, rebuilt from the parsed arguments so it can be pasted back."""
    words = ["camlidar", "report", args.result, args.data, "-o", args.output]
    for flag, value in (("--init", args.init), ("--truth", args.truth)):
        if value:
            words += [flag, value]
    words += ["--views", str(args.views), "--slice-width-cm", f"{args.slice_width_cm:g}",
              "--slice-width-deg", f"{args.slice_width_deg:g}",
              "--slice-points", str(args.slice_points)]
    for opt in args.data_option:
        words += ["--data-option", opt]
    for flag, _, _ in BAG_FLAGS:
        value = getattr(args, flag[2:].replace("-", "_"), None)
        if value is not None:
            words += [flag, value]
    return shlex.join(words)


def run(args: argparse.Namespace) -> int:
    from camlidar.cli.options import data_options, method_kind, print_read_notes
    from camlidar.errors import InputFormatError
    from camlidar.eval.report import render_report
    from camlidar.io.atomic import check_output_path, write_text_atomic
    from camlidar.io.calibration_file import load_result
    from camlidar.io.dataset import load_dataset

    if args.views < 0:
        raise InputFormatError(f"--views {args.views}: must be 0 or more")
    check_output_path(args.output)
    result = load_result(args.result)
    initial = load_result(args.init) if args.init else None
    ds = load_dataset(args.data, data_options(args, method_kind(result.method)))
    print_read_notes(ds.observations)
    truth = load_result(args.truth) if args.truth else ds.truth
    from camlidar.eval.overlay import views_for

    views = views_for(ds.observations, result)[: args.views] \
        if hasattr(ds.observations, "laser_views") else []
    slices, note = _slices(args, result, ds.observations,
                           {"initial guess": initial, "truth": truth})
    text = render_report(result, views, command=_command(args), initial=initial, truth=truth,
                         data_label=ds.source, slices=slices, slices_note=note)
    write_text_atomic(args.output, text)
    print(f"wrote {args.output} ({len(views)} overlay views, "
          + ("cost slices" if slices is not None else "no cost slices: " + note) + ")")
    return 0


def _slices(args: argparse.Namespace, result: Any, observations: Any,
            others: dict[str, Any]) -> tuple[Any, str]:
    """Cost slices of the result's method through the result, or (None, why not).

    ``others`` maps names to results (or None) whose extrinsic is scored too.
    """
    import math

    from camlidar.errors import InputFormatError
    from camlidar.eval.cost_slices import cost_slices
    from camlidar.methods.registry import get_objective, registered_methods

    if args.slice_points == 0:
        return None, "skipped (--slice-points 0)"
    if args.slice_points < 3 or args.slice_points % 2 == 0:
        raise InputFormatError(f"--slice-points {args.slice_points}: must be odd and >= 3, or 0")
    if not (args.slice_width_cm > 0 and args.slice_width_deg > 0):
        raise InputFormatError("--slice-width-cm and --slice-width-deg must be positive")
    method = registered_methods().get(result.method)
    build = get_objective(result.method)
    if method is None or build is None:
        return None, f"method {result.method!r} registers no objective to slice"
    # The result records the config it ran with; keys a newer version added take defaults.
    config = {**method.defaults,
              **{k: v for k, v in result.config.items() if k in method.defaults}}
    objective = build(observations, config, result)
    T = result.get(objective.parent, objective.child).T
    scored = {}
    for name, other in others.items():
        if other is None:
            continue
        try:
            scored[name] = other.get(objective.parent, objective.child).T
        except InputFormatError:
            continue  # that result does not hold this extrinsic: nothing to score
    return cost_slices(objective, T, args.slice_width_cm / 100.0,
                       math.radians(args.slice_width_deg), args.slice_points, scored), ""
