"""``camlidar evaluate RESULT --truth TRUTH [--json]``."""

from __future__ import annotations

import argparse
import json
from typing import Any


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("result", help="result file (YAML)")
    p.add_argument("--truth", required=True, help="ground-truth file in the result schema")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    from camlidar.eval.errors import compare_results
    from camlidar.io.calibration_file import load_result

    result, truth = load_result(args.result), load_result(args.truth)
    errors = compare_results(result, truth)
    got, want = result.clock_offset_ms(), truth.clock_offset_ms()
    readout = result.rolling_shutter_estimate_ms()
    true_readout_ms = 1000.0 * truth.rolling_shutter_s()
    if args.json:
        doc: dict[str, Any] = {"method": result.method,
                               "extrinsics": [e.as_dict() for e in errors]}
        if got is not None and want is not None:
            doc["clock_offset_error_ms"] = got[0] - want[0]
        if readout is not None:
            doc["rolling_shutter_error_ms"] = readout[0] - true_readout_ms
        print(json.dumps(doc))
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{result.method} against truth")
    for col in ("extrinsic", "rotation error (deg)", "translation error (m)", "NEES (6 dof)"):
        table.add_column(col, justify="right")
    for e in errors:
        table.add_row(f"T_{e.parent}_{e.child}", f"{e.rotation_deg:.4f}",
                      f"{e.translation_m:.4f}", "-" if e.nees is None else f"{e.nees:.2f}")
    Console().print(table)
    if got is not None and want is not None:
        print(_against("clock offset", "{:+.2f} ms", got, want[0]))
    if readout is not None:
        print(_against("rolling shutter", "{:.2f} ms readout", readout, true_readout_ms))
    return 0


def _against(label: str, form: str, got: tuple[float, float | None], want: float) -> str:
    """One line: an estimate (value, 1-sigma or None) against the truth, and the error."""
    err, sigma = got[0] - want, got[1]
    in_sigma = "" if sigma is None else f", {abs(err) / sigma:.2f} sigma"
    return (f"{label}: {form.format(got[0])} against {form.format(want)} "
            f"(error {err:+.2f} ms{in_sigma})")
