"""``camlidar overlay RESULT DATA -o IMAGE``: laser points projected into the image."""

from __future__ import annotations

import argparse

from camlidar.cli.options import add_bag_arguments


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("result", help="result file (YAML) whose extrinsic is drawn")
    p.add_argument("data", help="dataset folder or supported layout")
    p.add_argument("-o", "--output", required=True,
                   help="image file to write, in the format its name ends in: .png, .jpg, "
                   ".jpeg, .bmp, .tif or .tiff")
    p.add_argument("--view", type=int, default=0, help="which image of the dataset (default 0)")
    add_bag_arguments(p)


def run(args: argparse.Namespace) -> int:
    from camlidar.cli.options import data_options, method_kind, print_read_notes
    from camlidar.errors import InputFormatError
    from camlidar.eval.overlay import draw_overlay, views_for
    from camlidar.io.atomic import check_output_path
    from camlidar.io.calibration_file import load_result
    from camlidar.io.dataset import load_dataset
    from camlidar.io.image_file import check_image_suffix, write_image

    check_output_path(args.output)
    check_image_suffix(args.output)
    result = load_result(args.result)
    ds = load_dataset(args.data, data_options(args, method_kind(result.method)))
    print_read_notes(ds.observations)
    views = views_for(ds.observations, result)
    if not 0 <= args.view < len(views):
        raise InputFormatError(f"--view {args.view}: the dataset has {len(views)} views")
    view = views[args.view]
    T = result.get(view.image.frame, view.sensor_frame).T
    write_image(args.output, draw_overlay(view, T), bgr=True)
    print(f"wrote {args.output} ({view.label or 'view ' + str(args.view)})")
    return 0
