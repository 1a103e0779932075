"""Agreement and speed of the JAX peer (``jax_peer.py``) against the torch engine (hand-run).

Run from the repository root, with the engine to compare against on ``PYTHONPATH`` (the peer
itself imports no ergosense code)::

    PYTHONPATH=/tmp/base510 python benchmarks/peers/check_jax_peer.py           # ~3 min
    PYTHONPATH=/tmp/base510 python benchmarks/peers/check_jax_peer.py --quick   # ~1 min

Problems: synthetic 64 x 64 maps (``synthetic_maps(range(S), seed=0)``), N = 3 objectives, one
agent carrying all three sensors, T = 100, K = 10, budget 0.25, the engine's default settings.
Both solvers start from the engine's own initial controls and logits (the seeded draws of
``ergosense.solver``).

1. Gradient at the initial iterate: loss and gradient of the engine's objective (its hand-made
   backward) against ``jax.grad`` of the peer's, float32 and float64. This isolates the
   mathematics from the chaos of 300 Adam steps.
2. Agreement after ``--iterations`` (300) Adam steps, float32 and float64: max |difference| of
   the final positions (and relaxed decisions), relative difference of the final losses and
   terms, next to the yardstick of the engine against itself started one ulp away (how much
   the problem amplifies rounding noise). Also a padded batch (teams of 1-3 agents with random
   sensor subsets, solved as one padded batch by the engine, ``grouped=False``) for the masks.
3. Time per setup-iteration at batch 1, 25, 200 in float32, by the difference method
   ``(t(n) - t(1)) / (n - 1)`` (each the minimum over repeats), process CPU time and wall time;
   the peer's compile (lower + compile of the ``n``-iteration solver) is timed separately.
   Both trig options of the peer are timed. Process CPU time is the figure to read on a shared
   machine (wall time there includes the time the process waited for a core).

Everything runs on one core: ``torch.set_num_threads(1)`` and, for XLA,
``--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1`` (set here before jax is
imported, unless ``XLA_FLAGS`` is already set). XLA still hands the work between two threads in
turn, never both at once: over a long run its process CPU time equals its wall time, and
pinning the process to one core (``taskset -c 0``) leaves the time unchanged.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
from dataclasses import replace

os.environ.setdefault("XLA_FLAGS",
                      "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)  # float64 runs; float32 arrays stay float32

import jax_peer as jp  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)
torch.set_flush_denormal(True)

# the engine under comparison is whichever ``ergosense`` comes first on the path (commit 510a2a9's
# layout: ergosense.solver, ergosense.objective, ...), looked up by name at run time
ergosense = importlib.import_module("ergosense")
SolverSettings, make_problem = ergosense.SolverSettings, ergosense.make_problem
SingleIntegrator = importlib.import_module("ergosense.dynamics").SingleIntegrator
synthetic_maps = importlib.import_module("ergosense.maps").synthetic_maps
sensor_targets = importlib.import_module("ergosense.methods").sensor_targets
_objective = importlib.import_module("ergosense.objective")
mosse_objective, plain_objective = _objective.mosse_objective, _objective.plain_objective
_sensing = importlib.import_module("ergosense.sensing")
initial_logits, relaxed_decisions = _sensing.initial_logits, _sensing.relaxed_decisions
_solver = importlib.import_module("ergosense.solver")
initial_controls, _setup_seed = _solver.initial_controls, _solver._setup_seed
optimise_mosse, optimise_plain = _solver.optimise_mosse, _solver.optimise_plain

N_OBJ, T, K, BUDGET = 3, 100, 10, 0.25


# --------------------------------------------------------------------------- problems


def single_agent_problem(S: int, dtype=torch.float32):
    maps = synthetic_maps(range(S), n_maps=N_OBJ, seed=0)
    return make_problem(maps, [np.ones((1, N_OBJ), bool)] * S, BUDGET, T=T, K=K, dtype=dtype)


def padded_problem(S: int, dtype=torch.float32):
    """Teams of 1-3 agents, each agent a random non-empty sensor subset, every sensor carried."""
    rng = np.random.default_rng(7)
    teams = []
    for s in range(S):
        m = 1 + s % 3
        while True:
            team = rng.random((m, N_OBJ)) < 0.6
            if team.any(1).all() and team.any(0).all():
                break
        teams.append(team)
    maps = synthetic_maps(range(S), n_maps=N_OBJ, seed=0)
    return make_problem(maps, teams, BUDGET, T=T, K=K, dtype=dtype)


def engine_logits(problem, settings: SolverSettings) -> torch.Tensor:
    """The initial sensing logits ``(S, M, T, N + 1)`` that ``optimise_mosse`` draws."""
    seeds = [_setup_seed(settings.seed, int(s), 1) for s in problem.seeds.tolist()]
    return initial_logits(problem.budget, problem.sensor_mask, problem.T, seeds,
                          settings.logit_noise, dtype=problem.dtype,
                          exclusive=problem.one_sensor_at_a_time)


def np_dtype(problem):
    return np.float64 if problem.dtype == torch.float64 else np.float32


def peer_settings(problem, settings: SolverSettings) -> dict:
    w = settings.weights
    return dict(dt=problem.dt, u_max=problem.u_max, lengths=problem.domain.lengths,
                boundary_weight=w.boundary, lr=settings.lr)


def mosse_settings(problem, settings: SolverSettings) -> dict:
    w = settings.weights
    return dict(peer_settings(problem, settings), lr_sensing=settings.lr_sensing, beta=w.beta,
                budget_weight=w.budget)


def plain_inputs(problem, v0):
    return jp.plain_args(problem.xi_combined.numpy(), problem.starts.numpy(),
                         problem.agent_mask.numpy(), v0.numpy(), np_dtype(problem))


def mosse_inputs(problem, v0, z0, targets):
    return jp.mosse_args(problem.xi.numpy(), problem.xi_combined.numpy(), problem.starts.numpy(),
                         problem.agent_mask.numpy(), problem.sensor_mask.numpy(), v0.numpy(),
                         z0.numpy(), None if targets is None else targets.numpy(),
                         problem.n_samples.numpy(), np_dtype(problem))


# --------------------------------------------------------------------------- comparisons


def rel(a, b) -> float:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


def gradient_check(problem, settings, targets, trig="xla"):
    """Loss and gradient at the initial iterate, engine vs peer, both problems."""
    v0 = initial_controls(problem, settings)
    z0 = engine_logits(problem, settings)
    dyn = SingleIntegrator()
    ps = peer_settings(problem, settings)
    ms = mosse_settings(problem, settings)

    v = v0.clone().requires_grad_()
    x = dyn.rollout(problem.starts, v, problem.dt, problem.u_max)
    loss_t, _ = plain_objective(problem, x, None, settings.weights)
    loss_t.sum().backward()
    args = plain_inputs(problem, v0)
    kw = {k: ps[k] for k in ("dt", "u_max", "lengths", "boundary_weight")} | {"trig": trig}
    loss_j, g_j = jax.vmap(jax.value_and_grad(lambda *a: jp.plain_loss(*a, **kw)[0]))(
        args[3], *args[:3])
    plain = (rel(loss_j, loss_t.detach()), rel_norm(g_j, v.grad))

    v = v0.clone().requires_grad_()
    z = z0.clone().requires_grad_()
    x = dyn.rollout(problem.starts, v, problem.dt, problem.u_max)
    lam = relaxed_decisions(z, problem.sensor_mask, problem.agent_mask)
    loss_t, _ = mosse_objective(problem, x, None, lam, settings.weights, targets=targets)
    loss_t.sum().backward()
    a = mosse_inputs(problem, v0, z0, targets)
    kw = {k: ms[k] for k in ("dt", "u_max", "lengths", "beta", "budget_weight",
                             "boundary_weight")} | {"trig": trig}
    in_axes = (0,) * 7 + (None if targets is None else 0, 0)
    fn = jax.vmap(jax.value_and_grad(lambda *b: jp.mosse_loss(*b, **kw)[0], argnums=(0, 1)),
                  in_axes=in_axes)
    loss_j, (gv, gz) = fn(a[5], a[6], *a[:5], a[7], a[8])
    mosse = (rel(loss_j, loss_t.detach()), rel_norm(gv, v.grad), rel_norm(gz, z.grad))
    return plain, mosse


def rel_norm(a, b) -> float:
    """``max_s |a_s - b_s| / |b_s|`` over setups (Frobenius norms per setup)."""
    a = np.asarray(a, np.float64).reshape(len(b), -1)
    b = b.double().numpy().reshape(len(b), -1)
    return float(np.max(np.linalg.norm(a - b, axis=1) / np.linalg.norm(b, axis=1)))


def agreement(problem, settings, targets, trig="xla"):
    """Both optimisers for ``settings.iterations`` steps from the same start; differences.

    The yardstick (``ulp_*``): the engine against itself started from ``v0`` moved by one ulp
    towards ``+inf``, i.e. how much rounding-level noise the problem itself amplifies.
    """
    v0 = initial_controls(problem, settings)
    v0_ulp = torch.nextafter(v0, torch.full_like(v0, np.inf))
    z0 = engine_logits(problem, settings)
    out = {}
    x_t, _, rec = optimise_plain(problem, settings, init=v0, grouped=False)
    x_u, _, rec_u = optimise_plain(problem, settings, init=v0_ulp, grouped=False)
    peer = jp.plain_solve(*(a.numpy() for a in (problem.xi_combined, problem.starts,
                                                 problem.agent_mask, v0)),
                          iterations=settings.iterations, dtype=np_dtype(problem), trig=trig,
                          **peer_settings(problem, settings))
    out["plain"] = {
        "positions": float(np.abs(peer["positions"] - x_t.numpy()).max()),
        "loss": rel(peer["loss"], rec.terms["loss"]),
        "combined": rel(peer["terms"]["combined"], rec.terms["combined"]),
        "ulp_positions": float(np.abs(x_u.numpy() - x_t.numpy()).max()),
        "ulp_loss": rel(rec_u.terms["loss"], rec.terms["loss"]),
    }
    x_t, lam_t, _, rec = optimise_mosse(problem, settings, init=v0, targets=targets,
                                        grouped=False)
    x_u, _, _, rec_u = optimise_mosse(problem, settings, init=v0_ulp, targets=targets,
                                      grouped=False)
    peer = jp.mosse_solve(
        problem.xi.numpy(), problem.xi_combined.numpy(), problem.starts.numpy(),
        problem.agent_mask.numpy(), problem.sensor_mask.numpy(), v0.numpy(), z0.numpy(),
        None if targets is None else targets.numpy(), problem.n_samples.numpy(),
        iterations=settings.iterations, dtype=np_dtype(problem), trig=trig,
        **mosse_settings(problem, settings))
    out["mosse"] = {
        "positions": float(np.abs(peer["positions"] - x_t.numpy()).max()),
        "lambda": float(np.abs(peer["lam"] - lam_t.numpy()).max()),
        "loss": rel(peer["loss"], rec.terms["loss"]),
        "coverage": rel(peer["terms"]["coverage"], rec.terms["coverage"]),
        "combined": rel(peer["terms"]["combined"], rec.terms["combined"]),
        "relaxed_samples": rel(peer["terms"]["relaxed_samples"], rec.terms["relaxed_samples"]),
        "ulp_positions": float(np.abs(x_u.numpy() - x_t.numpy()).max()),
        "ulp_loss": rel(rec_u.terms["loss"], rec.terms["loss"]),
    }
    return out


# --------------------------------------------------------------------------- timing


def timed(fn, repeats: int) -> tuple[float, float]:
    """Minimum over ``repeats`` of ``(cpu seconds, wall seconds)`` of ``fn()``."""
    best_cpu = best_wall = float("inf")
    for _ in range(repeats):
        c, w = time.process_time(), time.perf_counter()
        fn()
        best_cpu = min(best_cpu, time.process_time() - c)
        best_wall = min(best_wall, time.perf_counter() - w)
    return best_cpu, best_wall


PEERS = ("xla", "poly")  # the peer's trig options, timed side by side


def time_batch(S: int, n: int, repeats: int, kind: str):
    """Per setup-iteration times (microseconds, ``(cpu, wall)``) of the engine and of the peer
    with each of :data:`PEERS`, and the peer's compile seconds ``(cpu, wall)`` per option, for
    ``kind`` in ``plain``/``mosse``."""
    problem = single_agent_problem(S)
    settings = SolverSettings()
    v0 = initial_controls(problem, settings)
    targets = sensor_targets(problem, "equal")
    z0 = engine_logits(problem, settings)

    def engine(iters):
        s = replace(settings, iterations=iters)
        if kind == "plain":
            return lambda: optimise_plain(problem, s, init=v0)
        return lambda: optimise_mosse(problem, s, init=v0, targets=targets)

    def peer(iters, trig):
        if kind == "plain":
            solver = jp.make_plain_solver(iterations=iters, trig=trig,
                                          **peer_settings(problem, settings))
            args = plain_inputs(problem, v0)
        else:
            solver = jp.make_mosse_solver(iterations=iters, trig=trig,
                                          **mosse_settings(problem, settings))
            args = mosse_inputs(problem, v0, z0, targets)
        c, w = time.process_time(), time.perf_counter()
        compiled = solver.lower(*args).compile()
        compile_s = (time.process_time() - c, time.perf_counter() - w)
        return (lambda: jax.block_until_ready(compiled(*args))), compile_s

    runs = {"torch": (engine(1), engine(n))}
    compile_s = {}
    for trig in PEERS:
        one, _ = peer(1, trig)
        many, compile_s[trig] = peer(n, trig)
        runs[trig] = (one, many)
    for one, _ in runs.values():  # warm-up
        one()
    rows = {}
    for name, (f1, fn) in runs.items():
        t1 = timed(f1, repeats)
        tn = timed(fn, repeats)
        rows[name] = tuple((b - a) / (n - 1) / S * 1e6 for a, b in zip(t1, tn, strict=True))
    return rows, compile_s


# --------------------------------------------------------------------------- main


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer setups, repeats, iterations")
    parser.add_argument("--iterations", type=int, default=300)
    args = parser.parse_args()
    quick = args.quick
    agree_S = 4 if quick else 8
    batches = [(1, 60), (25, 30), (200, 10)] if quick else [(1, 200), (25, 100), (200, 40)]
    repeats = 2 if quick else 5

    start = time.perf_counter(), time.process_time()
    print(f"engine: {os.path.dirname(ergosense.__file__)}  torch {torch.__version__}  "
          f"jax {jax.__version__}  numpy {np.__version__}  python {sys.version.split()[0]}")
    print(f"load average at start: {os.getloadavg()}  cpus: {os.cpu_count()}")
    print(f"XLA_FLAGS={os.environ['XLA_FLAGS']}  torch threads={torch.get_num_threads()}")

    # (dtype, the peer's trig option)
    variants = ((torch.float32, "xla"), (torch.float32, "poly"), (torch.float64, "xla"))
    print("\n## 1. loss and gradient at the initial iterate "
          f"(max over {agree_S} setups of relative differences)")
    print("mo-ss-e with equal per-sensor targets, and free (the team count n only), on a padded "
          "batch")
    print("| dtype | peer trig | plain loss | plain dv | mosse loss | mosse dv | mosse dz | "
          "free padded loss | free padded dv | free padded dz |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for dtype, trig in variants:
        problem = single_agent_problem(agree_S, dtype)
        settings = SolverSettings()
        (pl, pg), (ml, mv, mz) = gradient_check(problem, settings,
                                                sensor_targets(problem, "equal"), trig)
        _, (fl, fv, fz) = gradient_check(padded_problem(agree_S, dtype), settings, None, trig)
        print(f"| {str(dtype)[6:]} | {trig} | {pl:.1e} | {pg:.1e} | {ml:.1e} | {mv:.1e} | "
              f"{mz:.1e} | {fl:.1e} | {fv:.1e} | {fz:.1e} |")

    print(f"\n## 2. after {args.iterations} Adam steps (max over setups)")
    print("peer vs engine from the same start; yardstick: engine vs engine started one ulp away")
    print("| problem | dtype | peer trig | solver | max abs d positions | max abs d lambda | "
          "rel d loss | rel d combined | rel d coverage | rel d relaxed samples | "
          "yardstick d positions | yardstick rel d loss |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for label, build in (("single agent", single_agent_problem), ("teams 1-3, padded",
                                                                   padded_problem)):
        for dtype, trig in variants:
            problem = build(agree_S, dtype)
            settings = SolverSettings(iterations=args.iterations)
            out = agreement(problem, settings, sensor_targets(problem, "equal"), trig)
            p, m = out["plain"], out["mosse"]
            head = f"| {label} | {str(dtype)[6:]} | {trig}"
            print(f"{head} | plain | {p['positions']:.1e} | - | {p['loss']:.1e} | "
                  f"{p['combined']:.1e} | - | - | {p['ulp_positions']:.1e} | "
                  f"{p['ulp_loss']:.1e} |")
            print(f"{head} | mo-ss-e (equal) | {m['positions']:.1e} | {m['lambda']:.1e} | "
                  f"{m['loss']:.1e} | {m['combined']:.1e} | {m['coverage']:.1e} | "
                  f"{m['relaxed_samples']:.1e} | {m['ulp_positions']:.1e} | "
                  f"{m['ulp_loss']:.1e} |")

    print("\n## 3. time per setup-iteration, float32, single agent (microseconds; "
          "difference method); jax = peer with jnp.cos, poly = peer with cos_poly")
    print("| solver | batch | iters | torch cpu | jax cpu | poly cpu | torch wall | jax wall | "
          "poly wall | torch / jax | torch / poly | compile jax s | compile poly s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for kind in ("plain", "mosse"):
        for S, n in batches:
            rows, comp = time_batch(S, n, repeats, kind)
            (tc, tw), (jc, jw), (pc, pw) = rows["torch"], rows["xla"], rows["poly"]
            print(f"| {kind} | {S} | {n} | {tc:.1f} | {jc:.1f} | {pc:.1f} | {tw:.1f} | "
                  f"{jw:.1f} | {pw:.1f} | {tc / jc:.2f} | {tc / pc:.2f} | "
                  f"{comp['xla'][1]:.2f} | {comp['poly'][1]:.2f} |")
    wall, cpu = time.perf_counter() - start[0], time.process_time() - start[1]
    print(f"\nload average at end: {os.getloadavg()}; run wall {wall:.0f} s, cpu {cpu:.0f} s")


if __name__ == "__main__":
    main()
