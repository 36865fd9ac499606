"""Parsing of ``key=value`` options and config files shared by the subcommands."""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Any

import yaml

from camlidar.errors import InputFormatError

__all__ = ["BAG_FLAGS", "add_bag_arguments", "data_options", "method_kind", "parse_key_values",
           "read_config_file", "seed_argument"]

# ROS bag inputs (DATA = .bag, ROS 2 bag folder, .db3 or .mcap); each flag is an alias of the
# data option of the same name, shared by every subcommand that reads DATA.
BAG_FLAGS = (
    ("--camera-topic", "TOPIC", "sensor_msgs/Image or CompressedImage topic; several cameras "
     "as a comma-separated list (camera 0 first)"),
    ("--lidar-topic", "TOPIC", "PointCloud2 (3D lidar) or LaserScan (2D LRF) topic"),
    ("--camera-info-topic", "TOPIC", "CameraInfo topic (default: camera_info beside the "
     "image); comma-separated, one per camera"),
    ("--odometry-topic", "TOPIC", "nav_msgs/Odometry topic (motion-lrf, pushbroom; 3D "
     "lidar: deskews each sweep to its image's time from the points' own times)"),
    ("--world-frame", "FRAME", "take the trajectory from /tf instead: poses in FRAME of the "
     "LRF or 3D lidar, or of --base-frame (pushbroom); moving and fixed transforms chained"),
    ("--base-frame", "FRAME", "vehicle frame of a pushbroom trajectory (default base_link)"),
    ("--sync-tolerance", "S", "seconds within which an image and a scan pair up"),
    ("--target", "FILE", "target YAML file (lrf-target methods)"),
)


def seed_argument(text: str) -> int:
    """argparse type of ``--seed``: an integer >= 0 (numpy's generators take no negative
    seed)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {value}")
    return value


def parse_key_values(items: list[str] | None, what: str = "option") -> dict[str, Any]:
    """``["a=1", "b=x"]`` -> ``{"a": 1, "b": "x"}``; values are read as YAML scalars."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise InputFormatError(f"{what} {item!r} is not of the form key=value")
        # YAML 1.1 reads "1:2" as the base-60 integer 62; ranges like frames=1:2 stay text.
        if re.fullmatch(r"[0-9:\s-]*:[0-9:\s-]*", raw):
            out[key.strip()] = raw
            continue
        try:
            out[key.strip()] = yaml.safe_load(raw) if raw else ""
        except yaml.YAMLError:
            out[key.strip()] = raw
    return out


def read_config_file(path: str | None) -> dict[str, Any]:
    """A YAML map of method options, or {} when no file is given."""
    if path is None:
        return {}
    from camlidar.io.yaml_file import read_yaml

    p = Path(path)
    doc = read_yaml(p, "config file")
    if doc is None:
        return {}
    if not isinstance(doc, dict):
        raise InputFormatError(f"config file {p}: must be a map of option: value")
    return doc


def add_bag_arguments(p: argparse.ArgumentParser) -> None:
    """The ``--data-option`` flag and the ROS bag topic flags, for commands that read DATA."""
    p.add_argument("--data-option", action="append", metavar="key=value", default=[],
                   help="reader option for DATA (e.g. frames=0:5, camera=2); repeatable")
    for flag, meta, what in BAG_FLAGS:
        p.add_argument(flag, metavar=meta, help=f"ROS bag: {what}")


def data_options(args: argparse.Namespace, kind: str | None) -> dict[str, Any]:
    """Reader options for ``args.data`` from ``--data-option`` and the bag flags.

    A bag holds data of several kinds, so for a bag the reader is told ``kind`` (the
    method's observation kind) unless the user named one with ``--data-option kind=...``.
    """
    from camlidar.io.rosbag_dataset import is_bag

    out = parse_key_values(args.data_option, "data option")
    for flag, _, _ in BAG_FLAGS:
        key = flag[2:].replace("-", "_")
        value = getattr(args, key, None)
        if value is not None:
            out[key] = value
    if kind is not None and is_bag(args.data):
        out.setdefault("kind", kind)
    return out


def method_kind(method_name: str) -> str | None:
    """Observation kind of the registered method that made a result, or None if unknown.

    ``overlay`` and ``report`` read DATA for a result; a bag needs to be told which kind of
    observations to build, and the result's method says which.
    """
    from camlidar.methods.registry import registered_methods

    method = registered_methods().get(method_name)
    return method.observation_kinds[0] if method is not None else None


def print_read_notes(observations: Any) -> None:
    """Print how a foreign recording (a ROS bag, a KITTI folder) was read: the pairing
    reports, the frames chosen, the deskewing and where a rig's mounting came from when
    not from the transforms, one indented line each, as every command that reads DATA
    does."""
    for sync in getattr(observations, "sync_reports", ()):
        for line in sync.summary().splitlines():
            print(f"  sync: {line}")
    for label, attr in (("frames", "frames_report"), ("deskew", "deskew_report"),
                        ("rig", "rig_report")):
        note = getattr(observations, attr, None)
        if note:
            print(f"  {label}: {note}")
