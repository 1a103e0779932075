"""A shared, file-locked cache of per-cell results (``.npz``), safe across processes and machines.

Entries are named by a hash of exactly the config that determines their content
(:func:`ergosense.experiment.config.cell_key`) and of the package's source code
(:func:`ergosense.core.artifacts.source_hash`: after any change to the code every entry is
computed again), written atomically, so any number of processes or
machines sharing the folder may read and write it (two computing the same entry write identical
content).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from ..core import artifacts
from .config import config_hash
from .io import read_npz, write_npz


def cached(cache_dir: Path | None, name: str, key: dict, compute) -> dict:
    """``compute()`` (a dict of arrays) memoised in ``cache_dir/<name>-<hash>.npz``.

    An advisory lock (``fcntl.flock`` on ``<entry>.lock``) makes concurrent jobs of a sweep that
    need the same entry compute it once: the others wait, then read it. Where locking is not
    available the jobs compute it independently (same content, atomic replace). An entry
    that cannot be read, whatever the error, is computed again and replaced.
    """
    if cache_dir is None:
        return compute()
    # the code too: an entry computed by other code is never served (the config alone would
    # let a changed engine read its predecessor's results under its own code version)
    path = Path(cache_dir) / f"{name}-{config_hash({**key, '_code': artifacts.source_hash()})}.npz"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        reason = None if os.access(path.parent, os.W_OK) else "not writable"
    except OSError as err:
        reason = err.strerror or str(err)
    if reason:
        raise OSError(f"cache folder {str(cache_dir)!r} cannot be created or written "
                      f"({reason}); expected a writable folder (set cache_dir to one)")
    with _locked(path.with_suffix(".lock")):
        if path.exists():
            try:
                return read_npz(path)
            except Exception:  # noqa: BLE001 - unreadable (a damaged copy: zip, zlib, format
                pass  # errors alike): recompute and replace
        arrays = compute()
        write_npz(path, arrays)
    return arrays


@contextlib.contextmanager
def _locked(lock_path: Path):
    try:
        import fcntl
    except ImportError:  # not POSIX
        yield
        return
    with open(lock_path, "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX)
        except OSError:  # file system without locks
            yield
            return
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
