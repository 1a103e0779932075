"""Shared preamble of the hand-run benchmarks: the standard workload's constants, the CPU
settings, machine description, tables, argument parsing.

Not a test and not part of the package; imported by the scripts in this folder when they are run
as ``python benchmarks/<name>.py`` (the script's folder is then on ``sys.path``).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]

#: The benchmarks' standard workload (benchmarks/README.md): 3 objectives, T = 100 steps,
#: K = 10 wave numbers per axis, 64 x 64 maps, budget 0.25.
N_OBJ, T, K, GRID, BUDGET = 3, 100, 10, 64, 0.25


def configure_torch() -> None:
    """One thread, denormals flushed: every benchmark runs under the same CPU settings."""
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)


def parse_args(description: str, *, with_clock: bool = False,
               methods: tuple[str, ...] = ()) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--quick", action="store_true",
                        help="smoke run of about 30 s or less (fewer repeats and iterations)")
    parser.add_argument("--out", type=Path, default=None,
                        help="also write the tables as markdown to this file")
    if with_clock:
        parser.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                            help="time with this process's CPU time (default; robust when "
                                 "other processes share the cores) or wall-clock time")
    if methods:
        parser.add_argument("--methods", nargs="+", default=list(methods), metavar="METHOD",
                            help=f"methods of ergosense.solve (default: {' '.join(methods)})")
    return parser.parse_args()


def clock(name: str):
    """The timer of ``--clock``: ``time.process_time`` (cpu) or ``time.perf_counter`` (wall)."""
    return time.process_time if name == "cpu" else time.perf_counter


def _cpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=5).stdout
        for line in out.splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _git_state() -> str:
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO,
                              capture_output=True, text=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "ergosense"], cwd=REPO,
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if not head:
        return "unknown"
    return f"{head} ({'ergosense/ has uncommitted changes' if dirty else 'clean ergosense/'})"


def machine_info() -> list[tuple[str, str]]:
    """``(key, value)`` pairs describing the machine and software of this run."""
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        affinity = os.cpu_count()
    try:
        load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load = "unknown"
    return [
        ("date", _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")),
        ("cpu", _cpu_model()),
        ("processor", platform.processor() or platform.machine()),
        ("cores", f"{os.cpu_count()} logical, {affinity} usable by this process"),
        ("load average at start (1/5/15 min)", load),
        ("platform", platform.platform()),
        ("python", platform.python_version()),
        ("torch", f"{torch.__version__} ({torch.get_num_threads()} thread(s), "
                  f"flush denormal on)"),
        ("numpy", np.__version__),
        ("ergosense commit", _git_state()),
    ]


@dataclass
class Table:
    title: str
    headers: list[str]
    rows: list[list[str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def add(self, *cells) -> None:
        self.rows.append([str(c) for c in cells])

    def text(self) -> str:
        widths = [max(len(h), *(len(r[i]) for r in self.rows)) if self.rows else len(h)
                  for i, h in enumerate(self.headers)]

        def line(cells):
            return "  ".join(c.rjust(w) if i else c.ljust(w)
                             for i, (c, w) in enumerate(zip(cells, widths, strict=True)))

        out = [self.title, "=" * len(self.title), line(self.headers),
               "  ".join("-" * w for w in widths)]
        out += [line(r) for r in self.rows]
        out += [f"  {n}" for n in self.notes]
        return "\n".join(out)

    def markdown(self) -> str:
        out = [f"### {self.title}", "", "| " + " | ".join(self.headers) + " |",
               "|" + "|".join(["---"] + ["---:"] * (len(self.headers) - 1)) + "|"]
        out += ["| " + " | ".join(r) + " |" for r in self.rows]
        if self.notes:
            out += [""] + [f"- {n}" for n in self.notes]
        return "\n".join(out)


class Report:
    """Collects the header and tables of one benchmark run; prints as it goes."""

    def __init__(self, title: str, settings: list[str]):
        self.title = title
        self.info = machine_info()
        self.settings = settings
        self.tables: list[Table] = []
        self.footer: list[str] = []
        print(title)
        print("=" * len(title))
        for k, v in self.info:
            print(f"{k}: {v}")
        for s in settings:
            print(s)
        print(flush=True)
        self._started = (time.perf_counter(), time.process_time())  # for the footer's totals

    def add(self, table: Table) -> None:
        self.tables.append(table)
        print(table.text())
        print(flush=True)

    def finish(self) -> None:
        """Record the run's wall and process CPU time since the header was printed (their ratio
        shows core contention)."""
        wall = time.perf_counter() - self._started[0]
        cpu = time.process_time() - self._started[1]
        try:
            load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
        except OSError:
            load = "unknown"
        self.footer = [
            f"total: wall {wall:.0f} s, process CPU {cpu:.0f} s (CPU/wall {cpu / wall:.2f}; "
            "1.00 = this single-threaded run had a core to itself)",
            f"load average at end (1/5/15 min): {load}",
        ]
        for line in self.footer:
            print(line)

    def markdown(self) -> str:
        out = [f"## {self.title}", ""]
        out += [f"- {k}: {v}" for k, v in self.info]
        out += [f"- {s}" for s in self.settings]
        for t in self.tables:
            out += ["", t.markdown()]
        if self.footer:
            out += [""] + [f"- {line}" for line in self.footer]
        return "\n".join(out) + "\n"

    def write(self, path: Path | None) -> None:
        if path is not None:
            path.write_text(self.markdown())
            print(f"wrote {path}")
