"""The engine side by side with its JAX peer (``peers/jax_peer.py``): speed, agreement (hand-run).

Run from the repository root (needs the ``bench`` extra: jax)::

    python benchmarks/peers.py                        # full run, about 3 minutes
    python benchmarks/peers.py --quick                # smoke run, about 40 s
    python benchmarks/peers.py --out benchmarks/RESULTS-peers.md   # also write markdown
    python benchmarks/peers.py --clock wall           # wall-clock instead of process CPU time

Workloads: synthetic 64 x 64 maps (``synthetic_maps(S, 3, 64, seed=0)``), N = 3 objectives, one
agent carrying all three sensors, T = 100, K = 10, budget 0.25, float32, the engine's default
:class:`~ergosense.SolverSettings` (300 Adam steps), batches of 1, 25 and 200 setups, for two
problems: the plain ergodic problem (``optimise_plain``) and the full MO-SS-E objective
(``optimise_mosse`` with equal per-sensor quotas, ``methods.sensor_targets(problem, "equal")``).
Both solvers start every setup from the same initial controls (the engine's seeded draw,
``initial_controls``) and logits (``initial_logits``, exactly as ``optimise_mosse`` draws them),
and the peer gets the engine's settings (learning rates, weights, ``dt``, ``u_max``, domain).

Timing is the method of ``engine.py``: each solver is timed at ``1`` and at ``n`` iterations,
each count's time the minimum over interleaved repeats after a warm-up, and one iteration costs
``(t(n) - t(1)) / (n - 1)``, reported per setup-iteration. The peer's executables are compiled
before they are timed; the compile (``lower`` + ``compile`` of the 300-step solver for the
batch's shapes, what the first call of a new shape costs) is reported on its own. jax's one-time
start-up is excluded from it (a small solve at the start; its time is in the header). The peer
runs with ``trig="xla"`` (``jnp.cos``, its default) and ``trig="poly"`` (its vectorisable
cosine polynomial).
The engine runs eagerly (``solver.compile=false``) and through its compiled whole step
(``solver.compile=true``, :mod:`ergosense.core.compiled`), side by side in the same repeats;
the compiled step's first solve of a shape (its compile) is reported on its own as well.

One core for both: the process is pinned to one core (``os.sched_setaffinity``) before jax
starts, torch runs one thread, and ``XLA_FLAGS`` asks XLA for one thread
(``--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1``, unless already set).
The flags alone do not make XLA single-threaded: unpinned, its runtime keeps a second core busy
part of the time (on two cores about 1.7 s of process CPU per second of wall time), so pinning is
what holds it to one core, as jax's maintainers advise (jax-ml/jax#1539). The clock is process
CPU time by default (see ``engine.py``; pinned, it equals wall time on an idle core).

Agreement (not a test; printed, not asserted): after the full 300 steps, the relative difference
of the final losses (the engine's ``record.loss`` against the peer's ``loss``), max and median
over setups, and the max absolute difference of the positions (and, for MO-SS-E, of the relaxed
decisions), for each peer option. Next to it a yardstick: the engine against itself started from
``v0`` moved one ulp towards ``+inf``, i.e. how much rounding-level noise 300 Adam steps amplify;
a peer difference of the yardstick's order is rounding, not a different objective.

Checks (tables after the timing, on 8 setups), float32 (both peer options) and float64:

1. the loss and gradient at the initial iterate: the engine's (its hand-made backward, read
   through a solver callback after one step) against ``jax.grad`` of the peer's loss, relative
   differences per setup (norms over each setup's gradient), max over setups: the mathematics
   without the chaos of 300 Adam steps;
2. the agreement after 300 steps in float64 (single agent), and on a padded batch of teams of
   1-3 agents with random sensor subsets (both problems; MO-SS-E with the team budget only,
   ``targets=None``), solved by the engine as a user calls it (one team size at a time; its
   padded agents come back at their start, so only real agents are compared).

``--quick``: batch 25 only, 40 steps (also for the agreement, so the yardstick is smaller),
2 repeats, checks on 4 setups without the ``poly`` variant.

Only public functions of the engine are used (``make_problem``, ``optimise_plain``,
``optimise_mosse``, ``SolverSettings``, ``methods.sensor_targets``, ``synthetic_maps``,
``initial_controls``, ``initial_logits``, ``setup_seed``, solver callbacks).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace
from importlib.metadata import version

# one core for torch and XLA alike, fixed before jax creates its thread pool (module docstring)
CORE = max(os.sched_getaffinity(0))
os.sched_setaffinity(0, {CORE})
os.environ.setdefault("XLA_FLAGS",
                      "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import jax  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from _bench import BUDGET, GRID, N_OBJ, K, Report, T, Table, clock, configure_torch, parse_args  # noqa: E402
from peers import jax_peer as jp  # noqa: E402

configure_torch()

from ergosense import SolverSettings, make_problem, optimise_mosse, optimise_plain  # noqa: E402
from ergosense.core.dynamics import SingleIntegrator  # noqa: E402
from ergosense.core.optimise import initial_controls  # noqa: E402
from ergosense.core.seeding import setup_seed  # noqa: E402
from ergosense.core.sensing import initial_logits  # noqa: E402
from ergosense.maps import synthetic_maps  # noqa: E402
from ergosense.methods import sensor_targets  # noqa: E402

TRIGS = ("xla", "poly")  # the peer's cosine options, timed side by side
PROBLEMS = {"plain": "plain ergodic (optimise_plain)",
            "mosse": "MO-SS-E, equal per-sensor quotas (optimise_mosse)"}

N1 = 1  # the short iteration count of the difference method
# (batch size, long iteration count) of the timing; repeats; Adam steps of the agreement runs;
# setups of the checks
# and the (dtype, peer trig) variants of the checks (the peer's poly is float32 only)
FULL = dict(batches=[(1, 200), (25, 100), (200, 40)], repeats=5, iterations=300, check_setups=8,
            check_variants=[(torch.float32, "xla"), (torch.float32, "poly"),
                            (torch.float64, "xla")])
QUICK = dict(batches=[(25, 40)], repeats=2, iterations=40, check_setups=4,
             check_variants=[(torch.float32, "xla"), (torch.float64, "xla")])

CLOCK = time.process_time  # set from --clock in main()


# --------------------------------------------------------------------------- problems


def single_agent_problem(S: int, dtype=torch.float32):
    maps = synthetic_maps(S, N_OBJ, GRID, seed=0)
    return make_problem(maps, np.ones((1, N_OBJ), dtype=bool), BUDGET, K=K, T=T, dtype=dtype)


def padded_problem(S: int, dtype=torch.float32):
    """Teams of 1-3 agents, each agent a random non-empty sensor subset, every sensor carried."""
    rng = np.random.default_rng(7)
    teams = []
    for s in range(S):
        while True:
            team = rng.random((1 + s % 3, N_OBJ)) < 0.6
            if team.any(1).all() and team.any(0).all():
                break
        teams.append(team)
    maps = synthetic_maps(S, N_OBJ, GRID, seed=0)
    return make_problem(maps, teams, BUDGET, K=K, T=T, dtype=dtype)


@dataclass
class Case:
    """One problem as both solvers see it: the same setups, settings and initial iterate."""

    kind: str  # "plain" or "mosse"
    problem: object
    settings: SolverSettings
    v0: torch.Tensor  # (S, M, T-1, 2)
    z0: torch.Tensor | None = None  # (S, M, T, N + 1), MO-SS-E only
    targets: torch.Tensor | None = None  # (S, N) or None (the team budget), MO-SS-E only

    @property
    def np_dtype(self):
        return np.float64 if self.problem.dtype == torch.float64 else np.float32


def make_case(kind: str, problem, settings: SolverSettings, targets: str | None = "equal"):
    check_covered(problem, settings)
    v0 = initial_controls(problem, settings)
    if kind == "plain":
        return Case(kind, problem, settings, v0)
    seeds = [setup_seed(settings.seed, int(s), "logits") for s in problem.seeds.tolist()]
    z0 = initial_logits(problem.budget, problem.sensor_mask, problem.T, seeds,
                        settings.logit_noise, dtype=problem.dtype, exclusive=True)
    return Case(kind, problem, settings, v0, z0, sensor_targets(problem, targets))


def check_covered(problem, settings: SolverSettings) -> None:
    """Refuse what the peer does not model (its module docstring), should a default change."""
    w = settings.objective
    if not (isinstance(problem.dynamics, SingleIntegrator) and problem.one_sensor_at_a_time
            and settings.temperature == 1.0 and w.control_weight == 0 and w.binarise == 0
            and getattr(w, "normalisation", "per_sensor") == "per_sensor"
            and settings.stop_patience == 0):
        raise SystemExit("the JAX peer models the single integrator, one sensor at a time, "
                         "temperature 1, per-sensor normalisation, no control or entropy term "
                         "and no early stopping; these settings differ")


# --------------------------------------------------------------------------- the two solvers


def engine_run(case: Case, iterations: int, v0: torch.Tensor | None = None,
               compile: str = "false"):
    """The engine's trajectory after ``iterations`` steps from ``case``'s initial iterate, eager
    (``compile="false"``) or through the compiled whole step (``"true"``)."""
    s = replace(case.settings, iterations=iterations, compile=compile)
    v0 = case.v0 if v0 is None else v0
    if case.kind == "plain":
        return optimise_plain(case.problem, s, init=v0)
    return optimise_mosse(case.problem, s, init={"parameters": v0, "logits": case.z0},
                          targets=case.targets)


def peer_kwargs(case: Case) -> dict:
    """The engine's settings in the peer's terms."""
    p, s, w = case.problem, case.settings, case.settings.objective
    kw = dict(lr=s.lr, dt=float(p.dt), u_max=float(p.u_max),
              lengths=tuple(float(x) for x in p.domain.lengths),
              boundary_weight=w.boundary_weight)
    if case.kind == "mosse":
        kw |= dict(lr_sensing=s.lr_sensing, beta=w.beta, budget_weight=w.budget_weight)
    return kw


def peer_args(case: Case) -> tuple:
    p = case.problem
    if case.kind == "plain":
        return jp.plain_args(p.xi_combined.numpy(), p.starts.numpy(), p.agent_mask.numpy(),
                             case.v0.numpy(), case.np_dtype)
    return jp.mosse_args(p.xi.numpy(), p.xi_combined.numpy(), p.starts.numpy(),
                         p.agent_mask.numpy(), p.sensor_mask.numpy(), case.v0.numpy(),
                         case.z0.numpy(), None if case.targets is None else case.targets.numpy(),
                         p.n_samples.numpy(), case.np_dtype)


def peer_compiled(case: Case, iterations: int, trig: str):
    """``(executable, seconds to lower and compile it)`` of the peer's solver for ``case``."""
    make = jp.make_plain_solver if case.kind == "plain" else jp.make_mosse_solver
    solver = make(iterations=iterations, trig=trig, **peer_kwargs(case))
    t0 = CLOCK()
    exe = solver.lower(*peer_args(case)).compile()
    return exe, CLOCK() - t0


def peer_run(exe, args) -> dict:
    return jax.tree_util.tree_map(np.asarray, jax.block_until_ready(exe(*args)))


# --------------------------------------------------------------------------- agreement


def rel_diff(a, b) -> np.ndarray:
    """``|a - b| / |b|`` element-wise, in float64."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return np.abs(a - b) / np.maximum(np.abs(b), np.finfo(np.float64).tiny)


def max_abs_real(a, b, agent_mask) -> float:
    """Max ``|a - b|`` over the real agents (``a``, ``b`` of shape ``(S, M, ...)``)."""
    d = np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64))
    return float(d[np.asarray(agent_mask)].max())


def agreement(case: Case, engine, peer: dict) -> dict:
    """The differences between the engine's trajectory and the peer's output dict."""
    mask = case.problem.agent_mask.numpy()
    rel = rel_diff(peer["loss"], engine.record.loss)
    out = {"loss_max": float(rel.max()), "loss_median": float(np.median(rel)),
           "positions": max_abs_real(peer["positions"], engine.positions.numpy(), mask)}
    if case.kind == "mosse":
        out["decisions"] = max_abs_real(peer["lam"], engine.decisions.numpy(), mask)
    return out


def yardstick(case: Case, engine, iterations: int) -> dict:
    """The engine against itself started one ulp away (module docstring)."""
    v_ulp = torch.nextafter(case.v0, torch.full_like(case.v0, np.inf))
    other = engine_run(case, iterations, v0=v_ulp)
    rel = rel_diff(other.record.loss, engine.record.loss)
    return {"loss_max": float(rel.max()),
            "positions": max_abs_real(other.positions.numpy(), engine.positions.numpy(),
                                      case.problem.agent_mask.numpy())}


# --------------------------------------------------------------------------- timing


def per_iteration(runs: dict, n: int, repeats: int) -> dict:
    """Seconds per iteration of each ``name: solve(iterations)`` in ``runs`` (``solve`` takes
    ``N1`` or ``n``); the difference method, the solvers' repeats interleaved."""
    for solve in runs.values():  # warm-up
        solve(N1)
    short = {k: [] for k in runs}
    long = {k: [] for k in runs}
    for _ in range(repeats):
        for k, solve in runs.items():
            for _ in range(2):  # the short count is cheap: twice as many
                t0 = CLOCK()
                solve(N1)
                short[k].append(CLOCK() - t0)
            t0 = CLOCK()
            solve(n)
            long[k].append(CLOCK() - t0)
    return {k: (min(long[k]) - min(short[k])) / (n - N1) for k in runs}


def batch_row(kind: str, S: int, n: int, cfg: dict) -> dict:
    """Timing, compile and agreement of one (problem, batch size)."""
    iterations = cfg["iterations"]
    case = make_case(kind, single_agent_problem(S), SolverSettings(iterations=iterations))
    args = peer_args(case)
    row = {"S": S, "n": n, "compile": {}, "agree": {}}
    engine = engine_run(case, iterations)
    row["yard"] = yardstick(case, engine, iterations)
    t0 = time.perf_counter()
    compiled = engine_run(case, iterations, compile="true")  # compiles this shape (cold start)
    row["compile"]["engine"] = time.perf_counter() - t0
    row["agree"]["compiled"] = {
        "loss_max": float(rel_diff(compiled.record.loss, engine.record.loss).max())}
    exes = {}
    for trig in TRIGS:
        full, row["compile"][trig] = peer_compiled(case, iterations, trig)
        row["agree"][trig] = agreement(case, engine, peer_run(full, args))
        exes[trig] = {N1: peer_compiled(case, N1, trig)[0],
                      n: full if n == iterations else peer_compiled(case, n, trig)[0]}
    runs = {"engine": lambda k: engine_run(case, k),
            "compiled": lambda k: engine_run(case, k, compile="true")}
    for trig in TRIGS:
        runs[trig] = lambda k, e=exes[trig]: jax.block_until_ready(e[k](*args))
    row["per"] = {k: v / S for k, v in per_iteration(runs, n, cfg["repeats"]).items()}
    return row


# --------------------------------------------------------------------------- checks


class _Gradients:
    """Solver callback: the loss and the gradients of the first step (the initial iterate)."""

    def __init__(self):
        self.loss = None
        self.grads = None

    def on_step(self, state):
        if self.loss is None:
            self.loss = state.loss.detach().clone()
            self.grads = [p.grad.detach().clone() for p in state.params.values()]


def _as_layout(grads, shape):
    """The gradient of shape ``shape`` among ``grads``, also if the engine stores that parameter
    channels-first ``(S, D, A, B)`` for a logical ``(S, A, B, D)``; ``None`` if absent."""
    for g in grads:
        if tuple(g.shape) == tuple(shape):
            return g
    for g in grads:
        if g.ndim == 4 and tuple(g.permute(0, 2, 3, 1).shape) == tuple(shape):
            return g.permute(0, 2, 3, 1)
    return None


def rel_norm(a, b) -> float:
    """``max_s |a_s - b_s| / |b_s|`` over setups (Frobenius norms per setup)."""
    if a is None or b is None:
        return float("nan")
    a = np.asarray(a, np.float64).reshape(len(b), -1)
    b = np.asarray(b, np.float64).reshape(len(b), -1)
    return float(np.max(np.linalg.norm(a - b, axis=1) / np.linalg.norm(b, axis=1)))


def gradient_check(case: Case, trig: str) -> tuple[float, float, float]:
    """``(rel d loss, rel d grad v, rel d grad z)`` at the initial iterate (max over setups)."""
    cb = _Gradients()
    s = replace(case.settings, iterations=1, grouped=False)  # one batch, every agent computed
    if case.kind == "plain":
        optimise_plain(case.problem, s, init=case.v0, callbacks=[cb])
    else:
        optimise_mosse(case.problem, s, init={"parameters": case.v0, "logits": case.z0},
                       targets=case.targets, callbacks=[cb])
    gv_t = _as_layout(cb.grads, case.v0.shape)
    args = peer_args(case)
    kw = {k: v for k, v in peer_kwargs(case).items() if k not in ("lr", "lr_sensing")}
    kw["trig"] = trig
    if case.kind == "plain":
        fn = jax.jit(jax.vmap(jax.value_and_grad(lambda *a: jp.plain_loss(*a, **kw)[0])))
        loss_j, gv_j = fn(args[3], *args[:3])
        return (float(rel_diff(loss_j, cb.loss.numpy()).max()), rel_norm(gv_j, gv_t),
                float("nan"))
    gz_t = _as_layout(cb.grads, case.z0.shape)
    in_axes = (0,) * 7 + (None if case.targets is None else 0, 0)
    fn = jax.jit(jax.vmap(
        jax.value_and_grad(lambda *a: jp.mosse_loss(*a, **kw)[0], argnums=(0, 1)),
        in_axes=in_axes))
    loss_j, (gv_j, gz_j) = fn(args[5], args[6], *args[:5], args[7], args[8])
    return (float(rel_diff(loss_j, cb.loss.numpy()).max()), rel_norm(gv_j, gv_t),
            rel_norm(gz_j, gz_t))


CHECK_PROBLEMS = (
    # (label, problem builder, kind, targets)
    ("single agent", single_agent_problem, "plain", None),
    ("single agent", single_agent_problem, "mosse", "equal"),
    ("teams 1-3, padded", padded_problem, "plain", None),
    ("teams 1-3, padded", padded_problem, "mosse", None),
)
KIND_LABEL = {("plain", None): "plain", ("mosse", "equal"): "MO-SS-E (equal quotas)",
              ("mosse", None): "MO-SS-E (team budget)"}


# --------------------------------------------------------------------------- report


def us(seconds: float) -> str:
    return f"{1e6 * seconds:,.1f}"


def pair(d: dict, key: str) -> str:
    """``xla / poly`` values of ``key`` in a per-trig dict of dicts."""
    return " / ".join(f"{d[t][key]:.1e}" for t in TRIGS)


def dtype_name(dtype) -> str:
    return str(dtype).replace("torch.", "")


def main() -> None:
    global CLOCK
    args = parse_args(__doc__.splitlines()[0], with_clock=True)
    CLOCK = clock(args.clock)
    cfg = QUICK if args.quick else FULL
    iterations = cfg["iterations"]

    # warm-ups: torch's first call, and jax's one-time start-up (timed for the header)
    warm = make_case("mosse", single_agent_problem(1), SolverSettings(iterations=2))
    engine_run(warm, 2)
    t0 = time.perf_counter()
    peer_run(peer_compiled(replace(warm, kind="plain"), 2, "xla")[0],
             peer_args(replace(warm, kind="plain")))
    startup = time.perf_counter() - t0

    report = Report(
        "ergosense engine vs JAX peer" + (" (--quick)" if args.quick else ""),
        [f"jax {jax.__version__} (jaxlib {version('jaxlib')}), backend "
         f"{jax.default_backend()}; XLA_FLAGS={os.environ['XLA_FLAGS']}; process pinned to "
         f"core {CORE}; jax start-up (first compile and run of the process, excluded from "
         f"the compile columns) {startup:.1f} s wall",
         f"workload: single agent with all N={N_OBJ} sensors, T={T}, K={K}, {GRID}x{GRID} "
         f"synthetic maps, float32, budget {BUDGET}, default SolverSettings "
         f"({iterations} Adam steps for the agreement), the same initial controls and logits",
         f"per-iteration time: difference of {N1} and n iterations ({args.clock} clock), each "
         f"the min over {cfg['repeats']} interleaved repeat(s), after a warm-up"],
    )

    # ---- timing and agreement per problem --------------------------------------------------
    for kind, title in PROBLEMS.items():
        headers = ["batch", "iters", "engine us/setup-iter", "engine compiled us/setup-iter",
                   "peer xla us/setup-iter", "peer poly us/setup-iter", "engine / xla",
                   "engine / poly", "compiled / xla", "compiled / poly", "compile s engine",
                   "compile s xla", "compile s poly", "compiled vs eager rel d loss max",
                   "rel d loss max (xla / poly)",
                   "rel d loss median (xla / poly)", "max abs d positions (xla / poly)"]
        if kind == "mosse":
            headers.append("max abs d decisions (xla / poly)")
        headers += ["yardstick rel d loss max", "yardstick max abs d positions"]
        table = Table(f"{title}: engine vs JAX peer", headers)
        for S, n in cfg["batches"]:
            r = batch_row(kind, S, n, cfg)
            per, agree = r["per"], r["agree"]
            cells = [S, f"{N1}->{n}", us(per["engine"]), us(per["compiled"]), us(per["xla"]),
                     us(per["poly"]), f"{per['engine'] / per['xla']:.2f}",
                     f"{per['engine'] / per['poly']:.2f}", f"{per['compiled'] / per['xla']:.2f}",
                     f"{per['compiled'] / per['poly']:.2f}", f"{r['compile']['engine']:.1f}",
                     f"{r['compile']['xla']:.2f}", f"{r['compile']['poly']:.2f}",
                     f"{agree['compiled']['loss_max']:.1e}",
                     pair(agree, "loss_max"), pair(agree, "loss_median"),
                     pair(agree, "positions")]
            if kind == "mosse":
                cells.append(pair(agree, "decisions"))
            cells += [f"{r['yard']['loss_max']:.1e}", f"{r['yard']['positions']:.1e}"]
            table.add(*cells)
        table.notes += [
            "us/setup-iter: one Adam step (forward, backward, update) per setup; engine: eager "
            "(solver.compile=false); engine compiled: solver.compile=true (the compiled whole "
            "step, ergosense.core.compiled); ratio < 1: the engine is faster",
            f"compile s: the peer's lower + compile of its {iterations}-step solver for this "
            f"batch's shapes ({args.clock} clock); the engine's first compiled solve of this "
            "shape in this process (wall, compile included; torch's on-disk cache may be warm); "
            "both paid on the first call of a new shape",
            "compiled vs eager: the relative difference of the final loss per setup, max",
            f"agreement after {iterations} steps from the same start (float32): relative "
            "difference of the final loss per setup (max, median), max abs difference of the "
            "positions" + (" and relaxed decisions" if kind == "mosse" else "")
            + "; yardstick: the engine against itself started one ulp away",
        ]
        report.add(table)

    # ---- checks ------------------------------------------------------------------------------
    S = cfg["check_setups"]
    grad = Table(f"Check 1: loss and gradient at the initial iterate ({S} setups, max over "
                 "setups of relative differences)",
                 ["problem", "objective", "dtype", "peer trig", "rel d loss", "rel d grad v",
                  "rel d grad z"])
    agree = Table(f"Check 2: agreement after {iterations} steps, float64 and padded teams "
                  f"({S} setups; real agents only)",
                  ["problem", "objective", "dtype", "peer trig", "rel d loss max",
                   "rel d loss median", "max abs d positions", "max abs d decisions",
                   "yardstick rel d loss max", "yardstick max abs d positions"])
    for dtype, trig in cfg["check_variants"]:
        if dtype == torch.float64:
            jax.config.update("jax_enable_x64", True)  # float32 arrays stay float32
        for label, build, kind, targets in CHECK_PROBLEMS:
            case = make_case(kind, build(S, dtype), SolverSettings(iterations=iterations),
                             targets)
            name = KIND_LABEL[(kind, targets)]
            dl, dv, dz = gradient_check(case, trig)
            grad.add(label, name, dtype_name(dtype), trig, f"{dl:.1e}", f"{dv:.1e}",
                     "-" if np.isnan(dz) else f"{dz:.1e}")
            if label == "single agent" and dtype == torch.float32:
                continue  # in the tables above
            engine = engine_run(case, iterations)
            exe, _ = peer_compiled(case, iterations, trig)
            a = agreement(case, engine, peer_run(exe, peer_args(case)))
            y = yardstick(case, engine, iterations)
            agree.add(label, name, dtype_name(dtype), trig, f"{a['loss_max']:.1e}",
                      f"{a['loss_median']:.1e}", f"{a['positions']:.1e}",
                      f"{a['decisions']:.1e}" if "decisions" in a else "-",
                      f"{y['loss_max']:.1e}", f"{y['positions']:.1e}")
    grad.notes += [
        "the engine's loss and gradients of its first Adam step (its own backward, read by a "
        "solver callback; one batch, grouped=False) against jax.value_and_grad of the peer's "
        "per-setup loss; gradients compared by their norm per setup",
        "teams 1-3, padded: each agent a random non-empty subset of the sensors, padded to "
        "M = 3; MO-SS-E with the team budget only (targets=None)",
    ]
    agree.notes += [
        "the engine solves the padded batch as a user calls it (one team size at a time); its "
        "padded agents come back at their start, the peer's keep their initial controls, so "
        "only real agents are compared",
        "yardstick: the engine against itself started one ulp away (module docstring)",
    ]
    report.add(grad)
    report.add(agree)

    report.finish()
    report.write(args.out)


if __name__ == "__main__":
    main()
