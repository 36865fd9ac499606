"""The calibration result file (YAML, schema ``camlidar_calibration: 1``).

The same schema is read for results, initial guesses (``--init``) and ground truth
(``--truth``). Writing is atomic; loading validates every field and raises
:class:`~camlidar.errors.InputFormatError` naming the one that is wrong.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from camlidar import __version__
from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.io.atomic import write_text_atomic
from camlidar.io.yaml_file import read_yaml

__all__ = ["SCHEMA_VERSION", "dump_result", "load_result", "parse_result", "save_result"]

SCHEMA_VERSION = 1

_HEADER = """\
# camlidar calibration result
# T: p_parent = T @ p_child (4x4, metres).
# covariance: 6x6 over xi = (rho_x, rho_y, rho_z, phi_x, phi_y, phi_z) [m, rad],
#   left perturbation T = Exp(xi) @ T_mean, in the parent frame; null when unknown.
# xyz_rpy: [x, y, z, roll, pitch, yaw] in metres and radians of the same T,
#   R = Rz(yaw) @ Ry(pitch) @ Rx(roll) (extrinsic x-y-z Euler angles).
# quaternion_xyzw: unit quaternion (x, y, z, w) of the rotation of T.
# T is read back; xyz_rpy only where T is left out (a guess written by hand), and
#   quaternion_xyzw never: they are for people and other tools.
"""


def _plain(value: Any) -> Any:
    """Convert numpy scalars/arrays and tuples into YAML-safe Python values."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (np.floating, float)):
        f = float(value)
        return f if math.isfinite(f) else str(f)
    if value is None or isinstance(value, (bool, int, str)):
        return value
    return str(value)


def _extrinsic_dict(e: Extrinsic) -> dict[str, Any]:
    return {
        "parent": e.parent,
        "child": e.child,
        "T": _plain(e.T),
        "covariance": None if e.covariance is None else _plain(e.covariance),
        "xyz_rpy": _plain(e.xyz_rpy()),
        "quaternion_xyzw": _plain(e.quaternion_xyzw()),
    }


def dump_result(result: CalibrationResult) -> str:
    """The YAML text of a result, with the convention spelled out in a header comment."""
    doc = {
        "camlidar_calibration": SCHEMA_VERSION,
        "camlidar_version": __version__,
        "method": result.method,
        "extrinsics": [_extrinsic_dict(e) for e in result.extrinsics],
        "diagnostics": _plain(dict(result.diagnostics)),
        "config": _plain(dict(result.config)),
    }
    # repr-precision floats: yaml writes float repr, so T round-trips bit for bit.
    return _HEADER + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=120)


def save_result(result: CalibrationResult, path: str | Path) -> Path:
    """Write ``result`` to ``path`` atomically (temp file + rename)."""
    return write_text_atomic(path, dump_result(result))


def _field(doc: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in doc:
        raise InputFormatError(f"{where}: missing field '{key}'")
    return doc[key]


def _matrix(value: Any, shape: tuple[int, int], where: str) -> np.ndarray:
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputFormatError(f"{where}: not a numeric {shape[0]}x{shape[1]} matrix") from None
    if a.shape != shape:
        raise InputFormatError(f"{where}: expected {shape[0]}x{shape[1]}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputFormatError(f"{where}: contains NaN or infinity")
    return a


def parse_result(doc: Any, source: str = "result") -> CalibrationResult:
    """Validate a loaded YAML document and build the :class:`CalibrationResult`."""
    if not isinstance(doc, Mapping):
        raise InputFormatError(f"{source}: not a camlidar calibration file (not a YAML map)")
    version = _field(doc, "camlidar_calibration", source)
    if version != SCHEMA_VERSION:
        raise InputFormatError(
            f"{source}: field 'camlidar_calibration' is {version!r}; this camlidar reads "
            f"schema {SCHEMA_VERSION}"
        )
    method = _field(doc, "method", source)
    if not isinstance(method, str):
        raise InputFormatError(f"{source}: field 'method' must be a string")
    items = _field(doc, "extrinsics", source)
    if not isinstance(items, list) or not items:
        raise InputFormatError(f"{source}: field 'extrinsics' must be a non-empty list")
    extrinsics = []
    for i, item in enumerate(items):
        where = f"{source}: extrinsics[{i}]"
        if not isinstance(item, Mapping):
            raise InputFormatError(f"{where}: not a map")
        parent, child = _field(item, "parent", where), _field(item, "child", where)
        if not isinstance(parent, str) or not isinstance(child, str):
            raise InputFormatError(f"{where}: 'parent' and 'child' must be frame names")
        if "T" not in item and "xyz_rpy" not in item:
            raise InputFormatError(f"{where}: missing field 'T' (a 4x4 matrix; a guess written "
                                   "by hand may give xyz_rpy instead)")
        if "T" in item:
            T = se3.validate_transform(_matrix(item["T"], (4, 4), f"{where}.T"), f"{where}.T")
        else:
            # a guess written by hand: six numbers rather than a 4x4 matrix
            v = item["xyz_rpy"]
            if not isinstance(v, list) or len(v) != 6:
                raise InputFormatError(f"{where}.xyz_rpy: expected 6 numbers [x, y, z, roll, "
                                       f"pitch, yaw] (metres, radians), got {v!r}")
            T = se3.transform_from_xyz_rpy(_matrix([v], (1, 6), f"{where}.xyz_rpy")[0])
        cov_raw = item.get("covariance")
        cov = None
        if cov_raw is not None:
            cov = se3.validate_covariance(
                _matrix(cov_raw, (6, 6), f"{where}.covariance"), f"{where}.covariance"
            )
        extrinsics.append(Extrinsic(T, parent, child, cov))
    diagnostics = doc.get("diagnostics") or {}
    config = doc.get("config") or {}
    if not isinstance(diagnostics, Mapping) or not isinstance(config, Mapping):
        raise InputFormatError(f"{source}: 'diagnostics' and 'config' must be maps")
    return CalibrationResult(method, tuple(extrinsics), dict(diagnostics), dict(config))


def load_result(path: str | Path) -> CalibrationResult:
    """Read and validate a result / initial-guess / truth file."""
    return parse_result(read_yaml(path), str(Path(path)))
