"""Sweep job folder names: the job's overrides, never a user's path.

``multirun/<name>/<job dir>``: the job's command-line overrides, sorted, as ``key=value`` joined
by ``,`` (keys that cannot change a result are left out). A value that looks like a path (``/``,
``\\``) or is longer than :data:`MAX_VALUE` characters is replaced by ``#`` and a short hash of it,
and a name longer than :data:`MAX_NAME` characters by one hash of the whole, so folder names are
short, flat and deterministic; ``job.json`` records the full overrides.
"""

from __future__ import annotations

import hashlib

EXCLUDED = ("experiment", "name", "progress", "threads", "cache_dir")
MAX_VALUE = 40
MAX_NAME = 160


def _short(text: str) -> str:
    return "#" + hashlib.sha256(text.encode()).hexdigest()[:10]


def job_dir_name(overrides) -> str:
    """The folder name of a job with these overrides (a list of ``key=value`` strings)."""
    parts = []
    for item in overrides:
        item = str(item)
        key, sep, value = item.partition("=")
        key = key.lstrip("+~")
        if key in EXCLUDED or key.startswith("hydra"):
            continue
        if any(c in value for c in "/\\") or len(value) > MAX_VALUE:
            value = _short(value)
        parts.append(f"{key}{sep}{value}")
    name = ",".join(sorted(parts))
    return _short(name) if len(name) > MAX_NAME else name
