"""Does a setup's plan depend on the other setups in its batch? (hand-run; float32, one thread)

Workload: 9 synthetic setups (64 x 64 maps, N = 3, budget 0.25, T = 100, K = 10, 100 Adam steps)
with teams of 1, 3, 5 and 10 agents carrying every sensor; each method solves the 9 together and
their first 3 alone, and the first 3 setups' positions and samples are compared bit for bit.
Two variants of Adam's update:

- ``padded``: as the engine runs it, torch's fused kernel on buffers ``ADAM_TAIL`` zeros longer
  than the parameters, so that no element of a parameter is updated by the kernel's scalar loop
  over the last ``numel mod`` (vector width) elements (``ergosense.core.step._fused_adam``);
- ``unpadded``: the same kernel on the parameters themselves (``ADAM_TAIL = 0``), as the engine
  ran it before.

Run from the repository root: ``python benchmarks/batch_dependence.py [--out FILE]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import BUDGET, GRID, N_OBJ, K, Report, T, Table, configure_torch  # noqa: E402

import ergosense as es  # noqa: E402
import ergosense.core.step as step_module  # noqa: E402
from ergosense.maps import synthetic_maps  # noqa: E402

METHODS = ("uniform", "greedy", "mosse_free", "mosse_equal", "mosse_systematic_polish")
TEAMS = (1, 3, 5, 10)
TAIL = step_module.ADAM_TAIL


def compare(method: str, agents: int) -> tuple[bool, float]:
    maps = synthetic_maps(9, N_OBJ, GRID, seed=agents)
    p = es.make_problem(maps, np.ones((agents, N_OBJ), bool), BUDGET, K=K, T=T,
                        dtype=torch.float32)
    settings = es.SolverSettings(iterations=100)
    together = es.solve(p, method, settings)
    alone = es.solve(p.select(np.arange(3)), method, settings)
    same = (torch.equal(together.positions[:3], alone.positions)
            and torch.equal(together.samples[:3], alone.samples))
    return same, float((together.positions[:3] - alone.positions).abs().max())


def main() -> None:
    configure_torch()
    out = Path(sys.argv[sys.argv.index("--out") + 1]) if "--out" in sys.argv else None
    report = Report("A setup's plan in a batch of 9 against the same setup among 3",
                    [f"methods: {', '.join(METHODS)}; teams of {TEAMS} agents; padding {TAIL}"])
    table = Table("First 3 setups bitwise equal (largest position difference)",
                  ["variant", *(f"{m} agents" for m in TEAMS), "bitwise"])
    for variant in ("padded", "unpadded"):
        step_module.ADAM_TAIL = TAIL if variant == "padded" else 0
        cells, same = [], 0
        for agents in TEAMS:
            results = [compare(method, agents) for method in METHODS]
            same += sum(r[0] for r in results)
            cells.append(f"{sum(r[0] for r in results)}/{len(METHODS)} "
                         f"({max(r[1] for r in results):.1e})")
        table.add(variant, *cells, f"{same} of {len(METHODS) * len(TEAMS)}")
    step_module.ADAM_TAIL = TAIL
    report.add(table)
    report.finish()
    report.write(out)


if __name__ == "__main__":
    main()
