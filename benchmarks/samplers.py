"""The sample choosers of the closed loop's team cells, this checkout against another (hand-run).

Workload: a closed-loop team cell's elements, E = 75 (25 setups x budgets 10 / 25 / 50 %),
heterogeneous teams of 3-10 agents (``experiment.setups.team_for``), N = 3 sensors, T = 100,
one sensor per agent and time:

- ``systematic``: systematic rounding (``mosse_systematic``'s sampler) of seeded relaxed
  decisions, peaked (uniform draws to the 4th power) so that samples collide;
- ``uniform, round 2 of 4``: ``uniform``'s samples of a mission's third round (steps 50-99),
  the executed past (steps 0-49, its samples ``uniform``'s own of the first half) continuing the
  round robin.

Each row is the median over ``--repeats`` calls in one fresh process per engine (``subprocess``,
one thread, pinned to one core), the engines alternating for ``--rounds`` rounds; the ratio is
the other checkout's time over this one's, the median of the rounds' paired ratios [range]. Both
engines' samples are compared: equal is required.

Run from the repository root::

    python benchmarks/samplers.py --other ../older-checkout [--rounds 3] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _bench import REPO, Report, Table  # noqa: E402

CODE = r"""
import hashlib, json, os, sys, time
os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
import numpy as np, torch
torch.set_num_threads(1); torch.set_flush_denormal(True)
import ergosense as es
from ergosense.experiment.setups import team_for
from ergosense.maps import synthetic_maps
from ergosense.mission import past_statistics
from ergosense.sampling.baselines import uniform_samples
from ergosense.sampling.systematic import systematic
repeats = int(sys.argv[1])
S, N, T = 25, 3, 100
budgets = (0.1, 0.25, 0.5)
teams = [team_for("heterogeneous", 3 + s % 8, N, 0, s) for s in range(S)]
maps = synthetic_maps(S, N, 32, seed=0)
elements = np.repeat(np.arange(S), len(budgets))
p = es.make_problem(maps[elements], [teams[s] for s in elements], list(budgets) * S, K=10,
                    T=T, seeds=list(range(len(elements))), dtype=torch.float32)
g = torch.Generator().manual_seed(0)
lam = torch.rand(p.n_setups, p.max_agents, T, N, generator=g, dtype=torch.float64) ** 4
lam = lam * p.onboard[:, :, None, :]
x = torch.rand(p.n_setups, p.max_agents, T, 2, generator=g, dtype=torch.float64)
half = p.with_counts((p.n_samples // 2).numpy())
from dataclasses import replace
first = uniform_samples(replace(half, T=T // 2), x[:, :, : T // 2].float())
later = replace(p, T=T // 2, past=past_statistics(p, x[:, :, : T // 2], first))
later = later.with_counts((p.n_samples - first.sum(dim=(1, 2, 3))).numpy())

def timed(fn):
    out, times = None, []
    for _ in range(repeats):
        t = time.perf_counter(); out = fn(); times.append(time.perf_counter() - t)
    return float(np.median(times)), hashlib.sha1(out.numpy().tobytes()).hexdigest()

rows = {
    "systematic": timed(lambda: systematic(lam, p.sensor_mask, p.agent_mask, p.n_samples)),
    "uniform, round 2 of 4": timed(lambda: uniform_samples(later, x[:, :, T // 2:].float())),
}
print(json.dumps(rows))
"""


def run(checkout: Path, repeats: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(checkout), "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", CODE, str(repeats)], capture_output=True,
                         text=True, env=env, check=True, cwd=checkout)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--other", type=Path, required=True, help="another checkout's root")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    report = Report("Closed-loop samplers: this checkout against another",
                    [f"other checkout: {args.other}", f"rounds: {args.rounds}, "
                     f"repeats per round: {args.repeats}"])
    this, other = [], []
    for _ in range(args.rounds):
        this.append(run(REPO, args.repeats))
        other.append(run(args.other.resolve(), args.repeats))
    table = Table("Median seconds per call (E = 75 elements, heterogeneous teams)",
                  ["sampler", "this", "other", "other / this [range]", "same samples"])
    for name in this[0]:
        mine = [r[name][0] for r in this]
        theirs = [r[name][0] for r in other]
        ratio = np.array(theirs) / np.array(mine)
        same = all(r[name][1] == this[0][name][1] for r in this + other)
        table.add(name, f"{np.median(mine):.4f}", f"{np.median(theirs):.4f}",
                  f"{np.median(ratio):.2f} [{ratio.min():.2f}, {ratio.max():.2f}]",
                  "yes" if same else "NO")
    report.add(table)
    report.finish()
    report.write(args.out)


if __name__ == "__main__":
    main()
