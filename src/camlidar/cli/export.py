"""``camlidar export RESULT --format tf|tf2|urdf|kalibr|kitti|json [-o FILE]``."""

from __future__ import annotations

import argparse

_FORMATS = ("tf", "tf2", "urdf", "kalibr", "kitti", "json")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("result", help="result file (YAML) to export")
    p.add_argument("--format", required=True, choices=_FORMATS,
                   help="tf: ROS 1 static_transform_publisher (x y z yaw pitch roll); "
                        "tf2: ROS 2 static_transform_publisher (--x .. --qw); urdf: fixed "
                        "joint; kalibr: T_cam_lidar YAML; kitti: Tr_velo_to_cam line; json")
    p.add_argument("--parent", help="parent frame (default: the result's first extrinsic)")
    p.add_argument("--child", help="child frame; the transform maps child points into parent")
    p.add_argument("-o", "--output", help="file to write (default: print)")


def run(args: argparse.Namespace) -> int:
    from camlidar.io.atomic import check_output_path
    from camlidar.io.calibration_file import load_result
    from camlidar.io.export import export_text, write_export

    if args.output:
        check_output_path(args.output)
    text = export_text(load_result(args.result), args.format, args.parent, args.child)
    if args.output:
        write_export(text, args.output)
        print(f"wrote {args.output}")
    else:
        print(text, end="")
    return 0
