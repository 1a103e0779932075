"""Atomic result files: a crash or a kill never leaves a partial file under a final name.

Every write goes to a temporary file in the target's directory, is flushed and fsync'ed, then
``os.replace``'d onto the final name (atomic on POSIX file systems, including the network file
systems SLURM clusters use for shared output directories).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp_path)`` then move the temporary file onto ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not os.access(path.parent, os.W_OK):
        raise PermissionError(f"results directory {path.parent} is not writable")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        write(tmp_path)
        with open(tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0o600; honour the umask instead
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_table(df: pd.DataFrame, path_stem: str | Path) -> tuple[Path, Path]:
    """Write ``<stem>.csv``, then ``<stem>.parquet``, whose presence marks completion."""
    stem = Path(path_stem)
    csv = atomic_write(stem.with_suffix(".csv"), lambda p: df.to_csv(p, index=False))
    pq = atomic_write(stem.with_suffix(".parquet"), lambda p: df.to_parquet(p, index=False))
    return pq, csv


def write_npz(path: str | Path, arrays: dict) -> Path:
    """Write ``arrays`` to an uncompressed ``.npz`` (atomically). Uncompressed because the
    bulk of a job's arrays are float maps and plans that deflate shrinks by ~15 % only, at
    ~1.4 s per closed-loop job's 33 MB ``plan.npz`` (0.04 s stored); ``np.load`` reads both."""

    def write(p: Path):
        with open(p, "wb") as fh:
            np.savez(fh, **arrays)

    return atomic_write(path, write)


def read_npz(path: str | Path, keys=None) -> dict:
    """The arrays of an ``.npz`` file by name; only ``keys`` (reading only those) if
    given."""
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in (data.files if keys is None else keys)}


def write_json(path: str | Path, obj) -> Path:
    return atomic_write(path, lambda p: p.write_text(json.dumps(obj, indent=2, sort_keys=True)))
