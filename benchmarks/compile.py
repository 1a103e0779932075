"""``torch.compile`` of the MO-SS-E loss vs eager (hand-run; measures the lever, prints a table).

Run from the repository root::

    python benchmarks/compile.py            # batch 200, ~30 s (includes the cold compile)
    python benchmarks/compile.py --quick    # batch 25
    python benchmarks/compile.py --out benchmarks/RESULTS-compile.md

W1's workload (single agent, N = 3, T = 100, K = 10, float32, budget 0.25): the loss of one
Adam iteration of ``optimise_mosse`` (rollout, relaxed decisions, the full MO-SS-E objective)
written as one function of the parameters, run eagerly and through
``torch.compile(dynamic=False)``, each with ``torch.optim.Adam(fused=True)``. The relaxed
decisions use the masked softmax without the "all options open" shortcut, whose data-dependent
branch would break the compiled graph. Reported: the cold compile (first two iterations) and
milliseconds per iteration by the difference of 10 and 60 iterations.
"""

from __future__ import annotations

import math
import time

import numpy as np
import torch
from _bench import BUDGET, GRID, N_OBJ, K, Report, T, Table, configure_torch, parse_args

configure_torch()

from ergosense import SolverSettings, make_problem  # noqa: E402
from ergosense.core.objective import mosse_objective  # noqa: E402
from ergosense.core.optimise import channels_first_parameter, initial_controls  # noqa: E402
from ergosense.core.sensing import initial_logits, option_mask  # noqa: E402
from ergosense.maps import synthetic_maps  # noqa: E402


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    S = 25 if args.quick else 200
    report = Report("ergosense torch.compile lever" + (" (--quick)" if args.quick else ""),
                    [f"workload: {S} synthetic single-agent setups, N={N_OBJ}, T={T}, K={K}, "
                     f"float32, budget {BUDGET}, full MO-SS-E objective, fused Adam"])
    maps = synthetic_maps(S, N_OBJ, GRID, seed=0)
    problem = make_problem(maps, np.ones((1, N_OBJ), dtype=bool), BUDGET, K=K, T=T,
                           dtype=torch.float32)
    settings = SolverSettings()
    dyn = problem.dynamics
    opts = option_mask(problem.sensor_mask, problem.agent_mask).transpose(1, 2).unsqueeze(-1)

    def loss(v, z_leaf):
        x = dyn.rollout(problem.start_states, v, problem.dt)
        lam = torch.softmax(torch.where(opts, z_leaf, -math.inf), dim=1)[:, :-1]
        return mosse_objective(problem, x, None, lam.permute(0, 2, 3, 1),
                               settings.objective)[0].sum()

    def run(fn, n: int) -> float:
        v = initial_controls(problem, settings).requires_grad_()
        z = initial_logits(problem.budget, problem.sensor_mask, T, list(range(S)), 0.1)
        z_leaf, _ = channels_first_parameter(z)
        opt = torch.optim.Adam([v, z_leaf], lr=settings.lr, fused=True)
        t0 = time.perf_counter()
        for _ in range(n):
            opt.zero_grad(set_to_none=True)
            fn(v, z_leaf).backward()
            opt.step()
        return time.perf_counter() - t0

    table = Table("eager vs torch.compile", ["mode", "cold start s (2 iterations)",
                                             "ms/iter", "us/setup-iter"])
    for name, fn in (("eager", loss), ("torch.compile", torch.compile(loss, dynamic=False))):
        cold = run(fn, 2)
        per = (run(fn, 60) - run(fn, 10)) / 50
        table.add(name, f"{cold:.1f}", f"{1e3 * per:.2f}", f"{1e6 * per / S:.1f}")
    report.add(table)
    report.finish()
    report.write(args.out)


if __name__ == "__main__":
    main()
