"""Dataset folders: ``dataset.yaml`` + data files + ``truth.yaml``, and foreign folders.

A camlidar dataset folder holds ``dataset.yaml`` (``camlidar_dataset: 1``, ``kind`` naming
the observation family, and the kind's own fields: sensors, intrinsics, frames, files),
the data files it names, and, for simulated data, ``truth.yaml`` in the result schema.

Each kind registers a :class:`DatasetFormat` (writer and reader). Foreign layouts a user
already has (a KITTI drive, a Zhang–Pless toolbox folder, a ROS bag) register a
:class:`ForeignFormat` with a detector, so ``camlidar calibrate METHOD DATA`` takes them as
they are.
"""

from __future__ import annotations

import importlib
import shutil
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from camlidar.data.result import CalibrationResult
from camlidar.errors import InputFormatError
from camlidar.io.calibration_file import save_result
from camlidar.io.yaml_file import read_yaml

__all__ = [
    "ANY_KIND",
    "DATASET_FILE",
    "TRUTH_FILE",
    "DatasetFormat",
    "ForeignFormat",
    "LoadedDataset",
    "bool_option",
    "load_dataset",
    "register_foreign_format",
    "register_format",
    "write_dataset",
]

DATASET_FILE = "dataset.yaml"
TRUTH_FILE = "truth.yaml"
DATASET_SCHEMA = 1


def bool_option(options: Mapping[str, Any], key: str) -> bool | None:
    """Reader option ``key`` as true or false, None when not given; anything else raises
    InputFormatError (``--data-option deskew=true`` arrives as a bool)."""
    if key not in options:
        return None
    v = options[key]
    if not isinstance(v, bool):
        raise InputFormatError(f"option {key}: expected true or false, got {v!r}")
    return v

# Modules that register formats; importing them is deferred until a dataset is read or written.
FORMAT_MODULES: tuple[str, ...] = (
    "motion_lrf_dataset", "pushbroom_dataset", "scan_image_dataset", "kitti",
    "lrf_target_dataset", "tapas", "lcct", "rosbag_dataset", "board_scan_dataset",
)
# ForeignFormat.kind for a layout that holds several kinds (a ROS bag): the caller names the
# kind to build in options["kind"].
ANY_KIND = "*"


@dataclass(frozen=True)
class DatasetFormat:
    """Writer and reader of one dataset kind.

    ``write(observations, folder) -> dict`` writes the data files into ``folder`` and returns
    the kind's fields for ``dataset.yaml``; ``read(fields, folder, options) -> observations``
    is its inverse.
    """

    kind: str
    write: Callable[[Any, Path], dict[str, Any]]
    read: Callable[[Mapping[str, Any], Path, Mapping[str, Any]], Any]


@dataclass(frozen=True)
class ForeignFormat:
    """A layout camlidar did not write: ``detect(path)`` says whether it is one."""

    name: str
    kind: str
    detect: Callable[[Path], bool]
    read: Callable[[Path, Mapping[str, Any]], Any]


@dataclass(frozen=True)
class LoadedDataset:
    """Observations read from a folder or file, with their kind and truth if shipped."""

    kind: str
    observations: Any
    truth: CalibrationResult | None
    source: str


_FORMATS: dict[str, DatasetFormat] = {}
_FOREIGN: dict[str, ForeignFormat] = {}


def register_format(fmt: DatasetFormat) -> DatasetFormat:
    """Register the writer/reader of a dataset kind."""
    _FORMATS[fmt.kind] = fmt
    return fmt


def register_foreign_format(fmt: ForeignFormat) -> ForeignFormat:
    """Register a reader for a layout camlidar did not write."""
    _FOREIGN[fmt.name] = fmt
    return fmt


def _load_modules() -> None:
    for name in FORMAT_MODULES:
        importlib.import_module(f"camlidar.io.{name}")


def write_dataset(
    kind: str,
    observations: Any,
    out_dir: str | Path,
    truth: CalibrationResult | None = None,
    meta: Mapping[str, Any] | None = None,
) -> Path:
    """Write a dataset folder; all or nothing.

    Files go into a temp folder beside ``out_dir`` which is renamed into place at the end,
    so a failure leaves no half dataset. An existing non-empty ``out_dir`` is refused.
    """
    _load_modules()
    if kind not in _FORMATS:
        raise InputFormatError(f"no writer for dataset kind {kind!r}")
    out = Path(out_dir)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputFormatError(f"{out} already exists and is not an empty folder")
    parent = out.parent if str(out.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=parent))
    try:
        fields = _FORMATS[kind].write(observations, tmp)
        doc: dict[str, Any] = {"camlidar_dataset": DATASET_SCHEMA, "kind": kind}
        if meta:
            doc["meta"] = dict(meta)
        doc.update(fields)
        from camlidar.io.atomic import write_text_atomic

        write_text_atomic(tmp / DATASET_FILE, yaml.safe_dump(doc, sort_keys=False))
        if truth is not None:
            save_result(truth, tmp / TRUTH_FILE)
        if out.exists():
            out.rmdir()
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def load_dataset(path: str | Path, options: Mapping[str, Any] | None = None) -> LoadedDataset:
    """Read a camlidar dataset folder, or any registered foreign layout, from ``path``."""
    _load_modules()
    options = dict(options or {})
    p = Path(path)
    if not p.exists():
        raise InputFormatError(f"{p}: no such file or folder")
    ds_file = p / DATASET_FILE if p.is_dir() else p
    if ds_file.name == DATASET_FILE and ds_file.is_file():
        folder = ds_file.parent
        doc = read_yaml(ds_file)
        if not isinstance(doc, Mapping) or doc.get("camlidar_dataset") != DATASET_SCHEMA:
            raise InputFormatError(
                f"{ds_file}: field 'camlidar_dataset' must be {DATASET_SCHEMA}"
            )
        kind = doc.get("kind")
        if kind not in _FORMATS:
            known = ", ".join(sorted(_FORMATS)) or "none"
            raise InputFormatError(f"{ds_file}: unknown kind {kind!r} (known: {known})")
        obs = _FORMATS[kind].read(doc, folder, options)
        truth = None
        if (folder / TRUTH_FILE).is_file():
            from camlidar.io.calibration_file import load_result

            truth = load_result(folder / TRUTH_FILE)
        return LoadedDataset(str(kind), obs, truth, str(folder))
    for fmt in _FOREIGN.values():
        if fmt.detect(p):
            kind = str(options.get("kind")) if fmt.kind == ANY_KIND else fmt.kind
            return LoadedDataset(kind, fmt.read(p, options), None, str(p))
    known = ", ".join(sorted(_FOREIGN)) or "none"
    raise InputFormatError(
        f"{p}: not a camlidar dataset (no {DATASET_FILE}) and not a known layout ({known}); "
        f"for your own clouds and images write a {DATASET_FILE} beside them (README, 'Your "
        "own files')"
    )
