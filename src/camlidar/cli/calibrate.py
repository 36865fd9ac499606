"""``camlidar calibrate METHOD DATA [--init FILE] [--config FILE] [key=value ...] -o RESULT``."""

from __future__ import annotations

import argparse

import numpy as np

from camlidar.cli.options import add_bag_arguments


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("method", help="registered method name (see: camlidar methods)")
    p.add_argument("data", help="dataset folder (dataset.yaml) or a supported foreign layout")
    p.add_argument("options", nargs="*", metavar="key=value", help="method options")
    p.add_argument("-o", "--output", required=True, help="result file to write (YAML)")
    p.add_argument("--init", help="initial guess, in the result schema")
    p.add_argument("--config", help="YAML file of method options (key=value wins over it)")
    p.add_argument("--trajectory", metavar="FILE",
                   help="vehicle poses (TUM/KITTI) replacing the dataset's (pushbroom); "
                   "same as --data-option trajectory=FILE")
    p.add_argument("--executor", metavar="SPEC",
                   help="serial | local | dask://HOST:PORT (pushbroom); same as executor=SPEC")
    add_bag_arguments(p)


def run(args: argparse.Namespace) -> int:
    from camlidar.cli.options import (
        data_options,
        parse_key_values,
        print_read_notes,
        read_config_file,
    )
    from camlidar.errors import InputFormatError
    from camlidar.io.atomic import check_output_path
    from camlidar.io.calibration_file import load_result, save_result
    from camlidar.io.dataset import load_dataset
    from camlidar.methods.registry import get_method, resolve_config

    method = get_method(args.method)
    check_output_path(args.output)  # a mistyped -o fails now, not after the calibration
    given = {**read_config_file(args.config), **parse_key_values(args.options)}
    if args.executor:
        given["executor"] = args.executor
    config = resolve_config(method, given)
    initial = load_result(args.init) if args.init else None
    options = data_options(args, method.observation_kinds[0])
    if args.trajectory:
        options["trajectory"] = args.trajectory
    ds = load_dataset(args.data, options)
    print_read_notes(ds.observations)
    if ds.kind not in method.observation_kinds:
        raise InputFormatError(
            f"method {method.name!r} calibrates {', '.join(method.observation_kinds)} data; "
            f"{args.data} holds {ds.kind!r}"
        )
    result = method.calibrate(ds.observations, config, initial)
    save_result(result, args.output)
    e = result.primary
    held = e.held_covariance()
    print(f"{method.name}: {e.name} xyz_rpy = "
          + " ".join(f"{v:+.5f}" for v in e.xyz_rpy()) + " (m, rad)")
    if held is not None:
        sig = np.sqrt(np.diag(held[0]))
        print("  1-sigma (rho mm, phi deg): "
              + " ".join(f"{v * 1000:.2f}" for v in sig[:3]) + " | "
              + " ".join(f"{np.degrees(v):.3f}" for v in sig[3:])
              + (f" with {held[1]} unobservable direction(s) held (see the note)"
                 if held[1] else ""))
    clock = result.clock_offset_ms()
    if clock is not None:
        print(f"  clock offset: {clock[0]:+.2f}"
              + ("" if clock[1] is None else f" +- {clock[1]:.2f}")
              + " ms (camera stamp + offset = the lidar clock's time of the image)")
    readout = result.rolling_shutter_s()
    estimated = result.rolling_shutter_estimate_ms()
    if estimated is not None:
        print(f"  rolling shutter: {estimated[0]:.1f}"
              + ("" if estimated[1] is None else f" +- {estimated[1]:.1f}")
              + " ms readout, estimated (each point at its image row's time)")
    elif readout > 0.0:
        print(f"  rolling shutter: {1000.0 * readout:.1f} ms readout (each point at its "
              "image row's time)")
    # A direction the data do not determine (held at the start, its variance inflated) is
    # explained in the result's note; methods that can tell a weak direction say how to fix it.
    note = result.diagnostics.get("note")
    if isinstance(note, str) and note:
        print(f"  note: {note}")
    guidance = result.diagnostics.get("guidance")
    for line in guidance if isinstance(guidance, list) else []:
        print(f"  advice: {line}")
    print(f"wrote {args.output}")
    return 0
