"""Atomic result files: a failure never leaves a partial file under a final name; clear errors
for unwritable results folders."""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import stat
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _jobs import job_cfg

from ergosense.experiment import io
from ergosense.experiment.job import run_job

# =========================================================================== atomic writes


def test_atomic_write_success_leaves_only_the_final_file(tmp_path):
    target = tmp_path / "sub" / "x.txt"
    assert io.atomic_write(target, lambda p: p.write_text("hello")) == target
    assert target.read_text() == "hello"
    assert [p.name for p in target.parent.iterdir()] == ["x.txt"]


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_atomic_write_failure_leaves_nothing(tmp_path, exc):
    target = tmp_path / "results.parquet"

    def write(p: Path):
        p.write_bytes(b"partial" * 100)
        raise exc("disk on fire")

    with pytest.raises(exc, match="disk on fire"):
        io.atomic_write(target, write)
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_failure_keeps_existing_file(tmp_path):
    target = tmp_path / "plan.npz"
    io.write_npz(target, {"a": np.arange(5)})
    before = target.read_bytes()

    def write(p: Path):
        with open(p, "wb") as fh:
            fh.write(b"PK\x03\x04 half a zip")
        raise OSError("no space left on device")

    with pytest.raises(OSError, match="no space"):
        io.atomic_write(target, write)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["plan.npz"]
    np.testing.assert_array_equal(io.read_npz(target)["a"], np.arange(5))


def test_write_table_and_npz_round_trip(tmp_path):
    df = pd.DataFrame({"a": [1, 2], "b": ["x", "y"]})
    pq, csv = io.write_table(df, tmp_path / "results")
    assert pq.name == "results.parquet" and csv.name == "results.csv"
    pd.testing.assert_frame_equal(pd.read_parquet(pq), df)
    pd.testing.assert_frame_equal(pd.read_csv(csv), df)
    io.write_json(tmp_path / "j.json", {"b": 1, "a": [1, 2]})
    assert json.loads((tmp_path / "j.json").read_text()) == {"a": [1, 2], "b": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["j.json", "results.csv",
                                                          "results.parquet"]


def test_atomic_write_honours_umask(tmp_path):
    """Regression: files were 0o600 (tempfile.mkstemp's mode kept by os.replace)."""
    target = io.atomic_write(tmp_path / "results.csv", lambda p: p.write_text("a\n1\n"))
    plain = tmp_path / "plain.csv"
    plain.write_text("a\n1\n")
    assert stat.S_IMODE(target.stat().st_mode) == stat.S_IMODE(plain.stat().st_mode)


def _readonly_checks(ro: Path, cfg: dict) -> list[str]:
    """Write into read-only ``ro``; returns the error messages (run as a non-root user)."""
    messages = []
    try:
        io.atomic_write(ro / "results.csv", lambda p: p.write_text("x"))
        messages.append("NO ERROR")
    except PermissionError as err:
        messages.append(str(err))
    try:
        run_job(cfg, ro, cache_dir=None)
        messages.append("NO ERROR")
    except PermissionError as err:
        messages.append(str(err))
    messages.append(",".join(sorted(p.name for p in ro.iterdir())))
    return messages


def _as_nobody(queue, ro: str, cfg: dict):
    os.setgid(65534)
    os.setuid(65534)
    try:
        queue.put(_readonly_checks(Path(ro), cfg))
    except BaseException as err:  # noqa: BLE001 - report anything to the parent
        queue.put([f"{type(err).__name__}: {err}"])


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores directory permissions (see the "
                    "_as_nobody and regular-file variants)")
def test_readonly_results_dir_gives_clear_error(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        msgs = _readonly_checks(ro, job_cfg("method=uniform", "combine.strategy=equal"))
    finally:
        ro.chmod(0o755)
    assert "not writable" in msgs[0] and str(ro) in msgs[0]
    assert "not writable" in msgs[1]
    assert msgs[2] == ""


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to switch to user nobody")
def test_readonly_results_dir_gives_clear_error_as_nobody():
    base = Path(tempfile.mkdtemp(prefix="ergosense-ro-"))
    try:
        base.chmod(0o755)
        ro = base / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        ctx = multiprocessing.get_context("fork")
        queue = ctx.Queue()
        cfg = job_cfg("method=uniform", "combine.strategy=equal")
        proc = ctx.Process(target=_as_nobody, args=(queue, str(ro), cfg))
        proc.start()
        msgs = queue.get(timeout=60)
        proc.join(timeout=30)
    finally:
        shutil.rmtree(base, ignore_errors=True)
    assert len(msgs) == 3, msgs
    assert "not writable" in msgs[0] and str(ro) in msgs[0], msgs
    assert "not writable" in msgs[1], msgs
    assert msgs[2] == "", msgs


def test_results_path_under_a_regular_file_gives_clear_error(tmp_path):
    blocker = tmp_path / "afile"
    blocker.write_text("I am a file")
    with pytest.raises(OSError) as info:
        io.atomic_write(blocker / "results.csv", lambda p: p.write_text("x"))
    assert str(blocker) in str(info.value)
    with pytest.raises(OSError) as info:
        run_job(job_cfg("method=uniform"), blocker / "job", cache_dir=tmp_path / "cache")
    assert str(blocker) in str(info.value)
    assert blocker.read_text() == "I am a file"
    assert not (tmp_path / "cache").exists()  # failed before any computation


