"""MO-ES candidate weights searched by NSGA-II (config ``combine.candidates = nsga2``).

MO-ES scalarises ``N`` objective maps with a weight vector ``w`` on the probability simplex
``Delta^{N-1}``; each candidate ``w`` costs one trajectory optimisation, whose objective vector
``(Phi_i)_i`` (``N`` costs, lower is better) is the candidate's fitness. Instead of a fixed simplex
lattice, :func:`nsga2_candidates` searches the weights with pymoo's NSGA-II
(:class:`pymoo.algorithms.moo.nsga2.NSGA2`), one algorithm object per setup, all setups stepped in
lockstep through pymoo's ask-and-tell interface so that every generation of every setup is one
batched call of the (expensive) ``evaluate`` function.

Encoding: ``N`` decision variables in ``[0, 1]``; a pymoo :class:`~pymoo.core.repair.Repair`
(:class:`SimplexRepair`) normalises every individual onto the simplex (``x / sum(x)``, an all-zero
row becomes ``1 / N``), so the population itself -- and every weight handed to ``evaluate`` --
lies on the simplex. The initial population holds the ``N`` vertices (single-objective weights),
the centroid (equal weights) and seeded uniform (``Dirichlet(1)``) simplex points.

Also here: :func:`hypervolume` (pymoo's :class:`~pymoo.indicators.hv.HV`) and
:func:`reference_point`, a common reference point for comparing several fronts.

Everything is NumPy float64; ``S`` setups, ``P`` candidate slots, ``N`` objectives.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.evaluator import Evaluator
from pymoo.core.problem import Problem
from pymoo.core.repair import Repair
from pymoo.indicators.hv import HV
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM
from pymoo.problems.static import StaticProblem
from pymoo.termination.max_gen import MaximumGenerationTermination

from ..core.validation import check_integer
from .pareto import pareto_mask

__all__ = [
    "NSGA2Result",
    "SimplexRepair",
    "hypervolume",
    "nsga2_candidates",
    "reference_point",
    "setup_seed_sequence",
    "to_simplex",
]

Evaluate = Callable[[np.ndarray], np.ndarray]


# --------------------------------------------------------------------------------------------
# Argument checks
# --------------------------------------------------------------------------------------------


def _check_cost_array(costs, name: str) -> np.ndarray:
    arr = np.asarray(costs)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise ValueError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def _check_valid(valid, shape: tuple[int, ...], name: str = "valid") -> np.ndarray:
    if valid is None:
        return np.ones(shape, dtype=bool)
    mask = np.asarray(valid)
    if mask.dtype != bool:
        raise ValueError(f"{name} must be a boolean array of shape {shape}, got dtype {mask.dtype}")
    if mask.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got shape {tuple(mask.shape)}")
    return mask


# --------------------------------------------------------------------------------------------
# Simplex encoding
# --------------------------------------------------------------------------------------------


def to_simplex(x) -> np.ndarray:
    """Map rows of non-negative values onto the simplex.

    Negative entries are clipped to 0, each row is divided by its sum, and a row that sums to 0
    becomes the equal weights ``1 / N``.

    Args:
        x: ``(..., N)`` array.

    Returns:
        ``(..., N)`` float64 array, rows non-negative and summing to 1 (to rounding).
    """
    arr = np.clip(np.asarray(x, dtype=np.float64), 0.0, None) + 0.0  # + 0.0 turns -0.0 into 0.0
    total = arr.sum(axis=-1, keepdims=True)
    positive = total > 0.0
    n = arr.shape[-1]
    return np.where(positive, arr / np.where(positive, total, 1.0), 1.0 / n)


class SimplexRepair(Repair):
    """pymoo repair that puts every individual on the simplex (see :func:`to_simplex`)."""

    def _do(self, problem, X, **kwargs):
        """``X`` ``(n, N)`` decision variables -> ``(n, N)`` simplex weights."""
        return to_simplex(X)


def _initial_population(n_objectives: int, pop_size: int, seed: np.random.SeedSequence):
    """Vertices, centroid, then ``pop_size - N - 1`` seeded ``Dirichlet(1)`` points.

    Returns:
        ``(pop_size, N)`` float64 simplex weights.
    """
    n = n_objectives
    rng = np.random.default_rng(seed)
    random_points = rng.dirichlet(np.ones(n), size=pop_size - n - 1).reshape(-1, n)
    return np.concatenate([np.eye(n), np.full((1, n), 1.0 / n), random_points], axis=0)


# --------------------------------------------------------------------------------------------
# Seeds
# --------------------------------------------------------------------------------------------


def setup_seed_sequence(seed: int, setup: int) -> np.random.SeedSequence:
    """The default seed of setup ``setup``: ``SeedSequence(seed, spawn_key=(setup,))``.

    This is the ``setup``-th child of ``SeedSequence(seed).spawn(...)``, so it depends only on
    ``(seed, setup)`` and not on the number of setups in the batch. Pass it in ``setup_seeds`` to
    reproduce one setup of a batch on its own.
    """
    seed = check_integer(seed, name="seed", minimum=0, wrong_type=ValueError)
    setup = check_integer(setup, name="setup", minimum=0, wrong_type=ValueError)
    return np.random.SeedSequence(seed, spawn_key=(setup,))


def _child(ss: np.random.SeedSequence, key: int) -> np.random.SeedSequence:
    """Child ``key`` of ``ss`` built directly (``ss.spawn`` would mutate ``ss``'s counter)."""
    return np.random.SeedSequence(
        ss.entropy, spawn_key=(*ss.spawn_key, key), pool_size=ss.pool_size
    )


def _setup_sequences(seed, n_setups: int, setup_seeds) -> list[np.random.SeedSequence]:
    seed = check_integer(seed, name="seed", minimum=0, wrong_type=ValueError)
    if setup_seeds is None:
        return [setup_seed_sequence(seed, s) for s in range(n_setups)]
    if isinstance(setup_seeds, (str, bytes)) or not isinstance(setup_seeds, Sequence):
        raise ValueError(
            f"setup_seeds must be None or a sequence of {n_setups} seeds, got {setup_seeds!r}"
        )
    if len(setup_seeds) != n_setups:
        raise ValueError(
            f"setup_seeds must have one seed per setup (n_setups={n_setups}), "
            f"got {len(setup_seeds)}"
        )
    out = []
    for s, value in enumerate(setup_seeds):
        if isinstance(value, np.random.SeedSequence):
            out.append(value)
            continue
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(
                f"setup_seeds[{s}] must be an integer >= 0 or a numpy SeedSequence, got {value!r}"
            )
        out.append(np.random.SeedSequence(int(value)))
    return out


# --------------------------------------------------------------------------------------------
# Result
# --------------------------------------------------------------------------------------------


@dataclass
class NSGA2Result:
    """Every distinct candidate NSGA-II evaluated, per setup (padded to a common ``P``).

    The candidates are the union over all generations (initial population included), in the
    order they were first evaluated, with exact duplicate weight rows removed per setup (the
    first evaluation is kept). The union is returned rather than the final population because
    every candidate has already been paid for with a trajectory optimisation, and the final
    population is a subset of the union, so the union's non-dominated set is at least as good
    (in the Pareto sense and in hypervolume) as the final population's; NSGA-II's final
    population is capped at ``pop_size`` and truncated by crowding distance. ``in_final`` marks
    the final population for callers who want it.

    Padded slots (``valid`` False) hold NaN in ``weights`` and ``costs`` and ``-1`` in
    ``generation``.

    Attributes:
        weights: ``(S, P, N)`` candidate weights, on the simplex where valid.
        costs: ``(S, P, N)`` objective vector returned by ``evaluate`` for each candidate.
        valid: ``(S, P)`` bool, slot holds a real candidate.
        pareto: ``(S, P)`` bool, candidate is non-dominated among the setup's valid candidates
            (pymoo's non-dominated sorting, all criteria costs; exact ties are all kept).
        generation: ``(S, P)`` int64, generation the candidate was first evaluated in (``0`` is
            the initial population).
        in_final: ``(S, P)`` bool, candidate is in NSGA-II's final population.
        evaluations: ``(S,)`` int64, rows of the setup sent to ``evaluate`` (padding excluded,
            re-evaluated duplicates included); ``valid.sum(axis=1)`` is the distinct count.
        generations: ``(S,)`` int64, generations completed after the initial population (the
            requested number unless pymoo could not produce new offspring for the setup).
        calls: number of ``evaluate`` calls made (``generations + 1`` normally).
    """

    weights: np.ndarray
    costs: np.ndarray
    valid: np.ndarray
    pareto: np.ndarray
    generation: np.ndarray
    in_final: np.ndarray
    evaluations: np.ndarray
    generations: np.ndarray
    calls: int


def _stack_padded(rows: Sequence[np.ndarray], n_objectives: int) -> tuple[np.ndarray, np.ndarray]:
    """Stack per-setup weight rows ``(k_s, N)`` into ``(S, P, N)``, ``P = max_s k_s``.

    A setup with ``k_s < P`` is padded by repeating its last row (the centroid if it has none), so
    every row handed to ``evaluate`` is a valid simplex weight.

    Returns:
        ``(batch (S, P, N), counts (S,))``.
    """
    counts = np.array([len(r) for r in rows], dtype=np.int64)
    width = int(counts.max(initial=0))
    batch = np.full((len(rows), width, n_objectives), 1.0 / n_objectives)
    for s, r in enumerate(rows):
        k = len(r)
        if k:
            batch[s, :k] = r
            batch[s, k:] = r[-1]
    return batch, counts


def _check_returned_costs(costs, shape: tuple[int, ...], counts: np.ndarray, call: int):
    arr = np.asarray(costs)
    if arr.dtype == object or not np.issubdtype(arr.dtype, np.number):
        raise ValueError(
            f"evaluate must return a numeric array of shape {shape} (call {call}), "
            f"got dtype {arr.dtype}"
        )
    if arr.shape != shape:
        raise ValueError(
            f"evaluate must return costs of shape {shape} (S, P, N) (call {call}), "
            f"got shape {tuple(arr.shape)}"
        )
    arr = arr.astype(np.float64)
    real = np.arange(shape[1])[None, :] < counts[:, None]
    bad = ~np.isfinite(arr).all(axis=-1) & real
    if np.any(bad):
        s, p = (int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"evaluate returned non-finite costs {arr[s, p].tolist()} for setup {s}, "
            f"candidate {p} (call {call}); expected finite costs"
        )
    return arr


# --------------------------------------------------------------------------------------------
# Search
# --------------------------------------------------------------------------------------------


def nsga2_candidates(
    evaluate: Evaluate,
    n_setups: int,
    n_objectives: int,
    *,
    pop_size: int = 12,
    generations: int = 5,
    seed: int = 0,
    setup_seeds: Sequence | None = None,
) -> NSGA2Result:
    """Search MO-ES weights with NSGA-II, all setups batched into one ``evaluate`` per generation.

    Each setup runs its own pymoo NSGA-II (SBX ``eta=15, prob=0.9``, polynomial mutation
    ``eta=20``, rank-and-crowding survival, duplicate elimination, :class:`SimplexRepair`) with
    ``pop_size`` individuals and ``pop_size`` offspring per generation. The setups advance in
    lockstep: ``ask`` every setup, stack the offspring into one ``(S, P, N)`` batch (padding a
    setup with fewer offspring by repeating its last row), call ``evaluate`` once, drop the
    padding and ``tell`` every setup its costs. ``evaluate`` is therefore called
    ``generations + 1`` times (initial population, then each generation). A setup for which pymoo
    produces no new (non-duplicate) offspring stops there (its rows are then all padding); only if
    that happens to every setup are fewer calls made.

    Seeds: setup ``s`` uses ``setup_seeds[s]`` (an int or a ``SeedSequence``) if given, else
    :func:`setup_seed_sequence` ``(seed, s)``; two children of that sequence seed the random
    initial points and pymoo's generator. A setup's result depends only on its own seed and
    its own costs, not on the other setups in the batch, and is bitwise reproducible when
    ``evaluate`` is deterministic.

    Budget: ``pop_size * (generations + 1)`` evaluations per setup at most (defaults: 72, versus
    15 for the 0.25-step lattice with ``N = 3``).

    Args:
        evaluate: ``evaluate(weights)`` with ``weights`` ``(S, P, N)`` float64 on the simplex (a
            fresh array each call) returns the costs ``(S, P, N)`` (lower is better), finite on
            every real row; row ``[s, p]`` must depend only on ``weights[s, p]`` (and setup
            ``s``). Padded rows are evaluated and ignored.
        n_setups: ``S >= 1``.
        n_objectives: ``N >= 2``.
        pop_size: NSGA-II population size, ``>= N + 1`` (vertices plus centroid).
        generations: generations after the initial population, ``>= 0``.
        seed: base seed, an integer ``>= 0`` (ignored when ``setup_seeds`` is given).
        setup_seeds: optional per-setup seeds, length ``S``.

    Returns:
        :class:`NSGA2Result` with every distinct evaluated candidate per setup.

    Raises:
        ValueError: a bad argument, or ``evaluate`` returning the wrong shape or non-finite costs
            on a real row.
    """
    if not callable(evaluate):
        raise ValueError(f"evaluate must be callable (weights -> costs), got {evaluate!r}")
    n_setups = check_integer(n_setups, name="n_setups", minimum=1, wrong_type=ValueError)
    n = check_integer(n_objectives, name="n_objectives", minimum=2, wrong_type=ValueError)
    if isinstance(pop_size, bool) or not isinstance(pop_size, (int, np.integer)) or pop_size <= n:
        raise ValueError(
            f"pop_size must be an integer >= n_objectives + 1 = {n + 1} (the {n} vertices and "
            f"the centroid), got {pop_size!r}"
        )
    pop_size = int(pop_size)
    generations = check_integer(generations, name="generations", minimum=0, wrong_type=ValueError)
    sequences = _setup_sequences(seed, n_setups, setup_seeds)

    problem = Problem(n_var=n, n_obj=n, xl=np.zeros(n), xu=np.ones(n))
    algorithms = []
    for ss in sequences:
        algo_seed = int(_child(ss, 1).generate_state(1, dtype=np.uint64)[0])
        algorithm = NSGA2(
            pop_size=pop_size,
            sampling=_initial_population(n, pop_size, _child(ss, 0)),
            crossover=SBX(eta=15, prob=0.9),
            mutation=PM(eta=20),
            repair=SimplexRepair(),
            eliminate_duplicates=True,
        )
        algorithm.setup(
            problem, seed=algo_seed, termination=MaximumGenerationTermination(generations + 1)
        )
        algorithms.append(algorithm)

    # Per setup: first-evaluation record keyed by the weight row's bytes.
    seen: list[dict[bytes, int]] = [{} for _ in range(n_setups)]
    kept_w: list[list[np.ndarray]] = [[] for _ in range(n_setups)]
    kept_c: list[list[np.ndarray]] = [[] for _ in range(n_setups)]
    kept_g: list[list[int]] = [[] for _ in range(n_setups)]
    evaluations = np.zeros(n_setups, dtype=np.int64)
    completed = np.zeros(n_setups, dtype=np.int64)
    active = np.ones(n_setups, dtype=bool)
    calls = 0

    for gen in range(generations + 1):
        pops = [None] * n_setups
        for s, algorithm in enumerate(algorithms):
            if active[s]:
                pop = algorithm.ask()
                if pop is None or len(pop) == 0:
                    active[s] = False
                else:
                    pops[s] = pop
        if not active.any():
            break
        rows = [
            np.asarray(p.get("X"), dtype=np.float64).reshape(-1, n) if p is not None
            else np.empty((0, n))
            for p in pops
        ]
        batch, counts = _stack_padded(rows, n)
        costs = _check_returned_costs(evaluate(batch.copy()), batch.shape, counts, calls)
        calls += 1
        for s, pop in enumerate(pops):
            if pop is None:
                continue
            k = int(counts[s])
            f = costs[s, :k]
            Evaluator().eval(StaticProblem(problem, F=f), pop)
            algorithms[s].tell(infills=pop)
            evaluations[s] += k
            if gen > 0:
                completed[s] += 1
            for w_row, c_row in zip(rows[s], f, strict=True):
                key = w_row.tobytes()
                if key not in seen[s]:
                    seen[s][key] = len(kept_w[s])
                    kept_w[s].append(w_row)
                    kept_c[s].append(c_row)
                    kept_g[s].append(gen)

    width = max((len(k) for k in kept_w), default=0)
    weights = np.full((n_setups, width, n), np.nan)
    out_costs = np.full((n_setups, width, n), np.nan)
    valid = np.zeros((n_setups, width), dtype=bool)
    generation = np.full((n_setups, width), -1, dtype=np.int64)
    in_final = np.zeros((n_setups, width), dtype=bool)
    pareto = np.zeros((n_setups, width), dtype=bool)
    for s in range(n_setups):
        k = len(kept_w[s])
        if k:
            weights[s, :k] = np.stack(kept_w[s])
            out_costs[s, :k] = np.stack(kept_c[s])
            valid[s, :k] = True
            generation[s, :k] = kept_g[s]
            pareto[s, :k] = pareto_mask(out_costs[s, :k])  # the front TOPSIS ranks
        final = algorithms[s].pop
        if final is not None and len(final):
            final_x = np.asarray(final.get("X"), dtype=np.float64).reshape(-1, n)
            for row in final_x:
                index = seen[s].get(row.tobytes())
                if index is not None:
                    in_final[s, index] = True
    return NSGA2Result(
        weights=weights, costs=out_costs, valid=valid, pareto=pareto, generation=generation,
        in_final=in_final,
        evaluations=evaluations, generations=completed, calls=calls,
    )


# --------------------------------------------------------------------------------------------
# Hypervolume
# --------------------------------------------------------------------------------------------


def hypervolume(costs, reference, valid=None) -> float:
    """Hypervolume dominated by the valid rows of ``costs`` up to ``reference`` (pymoo ``HV``).

    All criteria are costs; the hypervolume is the Lebesgue measure of the points that are
    dominated by some valid row and dominate ``reference``. Rows that do not strictly dominate
    ``reference`` in every criterion add nothing; dominated rows add nothing, so passing a whole
    candidate set or only its Pareto front gives the same value. No normalisation is applied:
    compare fronts only under one common reference (see :func:`reference_point`).

    Args:
        costs: ``(P, N)`` objective vectors, finite on valid rows.
        reference: ``(N,)`` finite reference point.
        valid: optional ``(P,)`` bool mask (default all rows).

    Returns:
        The hypervolume (``0.0`` with no valid row).

    Raises:
        ValueError: bad shapes or dtypes, or non-finite values on valid rows / in ``reference``.
    """
    arr = _check_cost_array(costs, "costs")
    if arr.ndim != 2 or arr.shape[1] < 1:
        raise ValueError(f"costs must have shape (P, N) with N >= 1, got shape {tuple(arr.shape)}")
    ref = _check_cost_array(reference, "reference")
    if ref.shape != (arr.shape[1],):
        raise ValueError(
            f"reference must have shape ({arr.shape[1]},) (one value per criterion), "
            f"got shape {tuple(ref.shape)}"
        )
    if not np.all(np.isfinite(ref)):
        raise ValueError(f"reference must be finite, got {ref.tolist()}")
    mask = _check_valid(valid, (arr.shape[0],))
    points = arr[mask]
    if not np.all(np.isfinite(points)):
        raise ValueError("costs must be finite on valid rows")
    if len(points) == 0:
        return 0.0
    return float(HV(ref_point=ref)(points))


def reference_point(cost_sets, valids=None, *, margin: float = 0.1) -> np.ndarray:
    """A common hypervolume reference point for comparing several fronts.

    With ``hi_j`` and ``lo_j`` the largest and smallest value of criterion ``j`` over the valid
    rows of all sets, ``ref_j = hi_j + margin * span_j`` where ``span_j = hi_j - lo_j`` (or
    ``|hi_j|``, or ``1``, when that is zero). This is the usual "nadir plus 10% of the range":
    every valid point strictly dominates the reference, so the extreme points of each front
    contribute, and the sets are compared on the same box. For non-negative costs whose minimum
    is 0 it equals ``(1 + margin) * hi_j``.

    Args:
        cost_sets: a sequence of arrays ``(..., P_k, N)`` (same ``N``) -- e.g. the costs of the
            NSGA-II candidates and of the lattice candidates of one setup.
        valids: optional sequence of bool masks ``(..., P_k)`` aligned with ``cost_sets``
            (``None`` entries mean all rows).
        margin: ``> 0``, finite.

    Returns:
        ``(N,)`` float64 reference point.

    Raises:
        ValueError: an empty sequence, mismatched ``N``, bad masks, a bad ``margin``, no valid
            row at all, or non-finite values on valid rows.
    """
    if isinstance(cost_sets, np.ndarray) or not isinstance(cost_sets, Sequence):
        raise ValueError(
            "cost_sets must be a sequence of arrays (..., P, N), "
            f"got {type(cost_sets).__name__}"
        )
    if len(cost_sets) == 0:
        raise ValueError("cost_sets must hold at least one array (..., P, N), got none")
    if valids is None:
        valids = [None] * len(cost_sets)
    if not isinstance(valids, Sequence) or len(valids) != len(cost_sets):
        raise ValueError(
            f"valids must be None or a sequence of {len(cost_sets)} masks, got {valids!r}"
        )
    try:
        margin_f = float(margin)
    except (TypeError, ValueError):
        raise ValueError(f"margin must be a finite number > 0, got {margin!r}") from None
    if not np.isfinite(margin_f) or margin_f <= 0.0:
        raise ValueError(f"margin must be a finite number > 0, got {margin!r}")
    points = []
    n = None
    for k, (costs, valid) in enumerate(zip(cost_sets, valids, strict=True)):
        arr = _check_cost_array(costs, f"cost_sets[{k}]")
        if arr.ndim < 2:
            raise ValueError(
                f"cost_sets[{k}] must have shape (..., P, N), got shape {tuple(arr.shape)}"
            )
        if n is None:
            n = arr.shape[-1]
        elif arr.shape[-1] != n:
            raise ValueError(
                f"cost_sets[{k}] has N={arr.shape[-1]} criteria, expected N={n} like cost_sets[0]"
            )
        mask = _check_valid(valid, arr.shape[:-1], f"valids[{k}]")
        points.append(arr[mask].reshape(-1, n))
    allp = np.concatenate(points, axis=0)
    if len(allp) == 0:
        raise ValueError("cost_sets hold no valid row; expected at least one")
    if not np.all(np.isfinite(allp)):
        raise ValueError("cost_sets must be finite on valid rows")
    hi = allp.max(axis=0)
    lo = allp.min(axis=0)
    span = hi - lo
    span = np.where(span > 0.0, span, np.where(np.abs(hi) > 0.0, np.abs(hi), 1.0))
    return hi + margin_f * span
