"""Atomic file writes: a temp file in the target folder, then rename over the target."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from camlidar.errors import InputFormatError

__all__ = ["check_output_path", "write_atomic", "write_text_atomic"]


def check_output_path(path: str | Path) -> Path:
    """``path`` as a file that can be written: its folder exists and it is not a folder.

    Commands call it before their work, so that a mistyped ``-o`` fails at once instead of
    after a long calibration; raises InputFormatError naming the problem.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputFormatError(f"output folder {folder} does not exist")
    if path.is_dir():
        raise InputFormatError(
            f"output {path} is a folder; give a file name, e.g. {path / 'result.yaml'}"
        )
    return path


def write_atomic(path: str | Path, write: Callable[[IO[bytes]], Any]) -> Path:
    """Call ``write(fh)`` on a temp file beside ``path``, then rename it onto ``path``.

    Nothing is left at ``path`` if ``write`` raises: readers never see a half-written file.
    """
    path = check_output_path(path)
    folder = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp creates 0600; give the file the mode an ordinary open() would.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return write_atomic(path, lambda fh: fh.write(text.encode("utf-8")))
