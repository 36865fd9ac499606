"""Where a benchmark writes its JSON: ``--out NAME`` into benches/out, or a path as given."""

from __future__ import annotations

import os
from pathlib import Path

OUT = Path(__file__).resolve().parent / "out"


def output_path(out: str) -> Path:
    """The file ``--out`` names: a bare file name goes into benches/out; a path with a folder
    (relative to the working directory, or absolute) is used as given.

    Its folder is made here, before the run starts, so that a path that cannot be written
    stops the benchmark at once instead of after its trials (one-line message, exit 1).
    """
    p = Path(out)
    path = OUT / p if p.parent == Path(".") else p
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SystemExit(f"--out: cannot make the folder {path.parent}: {e.strerror}") from None
    if path.is_dir() or not os.access(path.parent, os.W_OK):
        raise SystemExit(f"--out: cannot write {path}")
    return path
