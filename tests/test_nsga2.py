"""NSGA-II weight search for MO-ES (``ergosense/combine/nsga2.py``).

The analytic objective: setup ``s`` has ``N`` anchor points ``a_{s,i}``; the cost of weights ``w``
is ``c_i(w) = |w - a_{s,i}|^2``. Its Pareto set is the convex hull of the anchors, so candidates
outside the hull are dominated.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

import ergosense as es
from ergosense.combine import CombineSettings, combine, nsga2

N = 3


def _anchors(n_setups: int, n: int = N, t: float = 0.6, seed: int = 1) -> np.ndarray:
    """``(S, N, N)`` anchors: ``t`` of the way from the centroid to random simplex points."""
    rng = np.random.default_rng(seed)
    centroid = np.full(n, 1.0 / n)
    return (1.0 - t) * centroid + t * rng.dirichlet(np.ones(n), size=(n_setups, n))


def _costs(weights: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """``(S, P, N)`` costs of ``weights`` ``(S, P, N)`` for ``anchors`` ``(S, N, N)``."""
    return ((weights[:, :, None, :] - anchors[:, None, :, :]) ** 2).sum(axis=-1)


class Recorder:
    """Analytic batched evaluate that records every call's weights."""

    def __init__(self, anchors: np.ndarray):
        self.anchors = anchors
        self.calls: list[np.ndarray] = []

    def __call__(self, weights: np.ndarray) -> np.ndarray:
        self.calls.append(np.array(weights, copy=True))
        return _costs(weights, self.anchors)


def _lattice(n: int, m: int) -> np.ndarray:
    rows = [k for k in itertools.product(range(m + 1), repeat=n) if sum(k) == m]
    return np.asarray(rows, dtype=np.float64) / m


def _brute_force_front(costs: np.ndarray) -> np.ndarray:
    """Non-dominated rows of ``costs`` ``(P, N)`` by the definition, pairwise."""
    p = len(costs)
    front = np.ones(p, dtype=bool)
    for i in range(p):
        for j in range(p):
            if all(costs[j] <= costs[i]) and any(costs[j] < costs[i]):
                front[i] = False
                break
    return front


def _assert_on_simplex(weights: np.ndarray) -> None:
    assert np.all(weights >= 0.0)
    np.testing.assert_allclose(weights.sum(axis=-1), 1.0, rtol=0, atol=1e-12)


def _assert_identical(a, b) -> None:
    for name in ("weights", "costs", "valid", "pareto", "generation", "in_final", "evaluations",
                 "generations"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        assert x.dtype == y.dtype, name
        assert x.tobytes() == y.tobytes(), name
    assert a.calls == b.calls


@pytest.fixture(scope="module")
def default_run():
    anchors = _anchors(4)
    recorder = Recorder(anchors)
    result = nsga2.nsga2_candidates(recorder, 4, N)
    return anchors, recorder, result


def test_one_batched_call_per_generation(default_run):
    _, recorder, result = default_run
    assert len(recorder.calls) == 5 + 1 == result.calls
    for w in recorder.calls:
        assert w.ndim == 3 and w.shape[0] == 4 and w.shape[2] == N
        _assert_on_simplex(w)
    np.testing.assert_array_equal(result.generations, [5, 5, 5, 5])
    assert np.all(result.evaluations <= 12 * 6)
    np.testing.assert_array_equal(
        result.evaluations, [sum(w.shape[1] for w in recorder.calls)] * 4
    )


@pytest.mark.parametrize("generations", [0, 2])
def test_call_count_follows_generations(generations):
    recorder = Recorder(_anchors(2))
    result = nsga2.nsga2_candidates(recorder, 2, N, pop_size=6, generations=generations)
    assert len(recorder.calls) == generations + 1 == result.calls
    assert all(w.shape[:1] == (2,) for w in recorder.calls)
    if generations == 0:
        assert result.weights.shape == (2, 6, N)
        assert result.valid.all()
        assert np.all(result.generation == 0)


def test_initial_population_holds_vertices_and_centroid(default_run):
    _, recorder, _ = default_run
    first = recorder.calls[0]
    assert first.shape == (4, 12, N)
    for s in range(4):
        np.testing.assert_allclose(first[s, :N], np.eye(N), atol=1e-15)
        np.testing.assert_allclose(first[s, N], np.full(N, 1.0 / N), atol=1e-15)


def test_result_on_simplex_distinct_and_padded(default_run):
    anchors, _, result = default_run
    S, P, _ = result.weights.shape
    assert result.valid.shape == result.pareto.shape == result.generation.shape == (S, P)
    for s in range(S):
        v = result.valid[s]
        k = int(v.sum())
        assert np.all(v[:k]) and not np.any(v[k:])  # valid slots first
        w = result.weights[s, v]
        _assert_on_simplex(w)
        assert len(np.unique(w, axis=0)) == k  # duplicates removed
        np.testing.assert_array_equal(result.costs[s, v], _costs(w[None], anchors[s : s + 1])[0])
        assert np.all(np.isnan(result.weights[s, ~v])) and np.all(np.isnan(result.costs[s, ~v]))
        assert np.all(result.generation[s, ~v] == -1)
        assert not np.any(result.pareto[s, ~v]) and not np.any(result.in_final[s, ~v])
        assert 0 < int(result.in_final[s].sum()) <= 12
        assert k <= int(result.evaluations[s])


def test_front_is_non_dominated_brute_force(default_run):
    _, _, result = default_run
    for s in range(result.weights.shape[0]):
        c = result.costs[s, result.valid[s]]
        front = result.pareto[s, result.valid[s]]
        np.testing.assert_array_equal(front, _brute_force_front(c))
        assert 0 < front.sum() < len(c)  # the anchors' hull excludes part of the simplex


def test_hypervolume_at_least_lattice(default_run):
    anchors, _, result = default_run
    lattice = _lattice(N, 4)  # the 15-point 0.25-step lattice
    assert lattice.shape == (15, N)
    for s in range(anchors.shape[0]):
        lat_costs = _costs(lattice[None], anchors[s : s + 1])[0]
        ns_costs = result.costs[s, result.valid[s]]
        ref = nsga2.reference_point([lat_costs, ns_costs])
        hv_lattice = nsga2.hypervolume(lat_costs[_brute_force_front(lat_costs)], ref)
        hv_nsga2 = nsga2.hypervolume(result.costs[s], ref, valid=result.pareto[s])
        assert hv_nsga2 >= hv_lattice * (1.0 - 0.01)
        # dominated rows add nothing to the hypervolume
        assert nsga2.hypervolume(ns_costs, ref) == pytest.approx(hv_nsga2, rel=1e-12)


def test_same_seed_identical_different_seed_differs():
    anchors = _anchors(3)
    a = nsga2.nsga2_candidates(Recorder(anchors), 3, N, pop_size=8, generations=3, seed=7)
    b = nsga2.nsga2_candidates(Recorder(anchors), 3, N, pop_size=8, generations=3, seed=7)
    c = nsga2.nsga2_candidates(Recorder(anchors), 3, N, pop_size=8, generations=3, seed=8)
    _assert_identical(a, b)
    assert a.weights.shape != c.weights.shape or not np.array_equal(
        a.weights, c.weights, equal_nan=True
    )
    # the setups of one batch get different seeds too
    assert not np.array_equal(a.weights[0], a.weights[1], equal_nan=True)


def test_setup_alone_equals_setup_in_batch():
    anchors = _anchors(3)
    batch = nsga2.nsga2_candidates(Recorder(anchors), 3, N, pop_size=8, generations=3, seed=4)
    for s in range(3):
        alone = nsga2.nsga2_candidates(
            Recorder(anchors[s : s + 1]), 1, N, pop_size=8, generations=3,
            setup_seeds=[nsga2.setup_seed_sequence(4, s)],
        )
        k = int(alone.valid[0].sum())
        assert int(batch.valid[s].sum()) == k
        for name in ("weights", "costs", "pareto", "generation", "in_final"):
            got = getattr(batch, name)[s, :k]
            want = getattr(alone, name)[0, :k]
            assert got.tobytes() == want.tobytes(), name
        assert batch.evaluations[s] == alone.evaluations[0]

    # explicit integer seeds: a setup's result does not depend on its position or neighbours
    seeded = nsga2.nsga2_candidates(
        Recorder(anchors[[2, 0]]), 2, N, pop_size=8, generations=3, setup_seeds=[33, 11]
    )
    alone = nsga2.nsga2_candidates(
        Recorder(anchors[[0]]), 1, N, pop_size=8, generations=3, setup_seeds=[11]
    )
    k = int(alone.valid[0].sum())
    assert seeded.weights[1, :k].tobytes() == alone.weights[0, :k].tobytes()
    # a SeedSequence passed in is not consumed: reusing it reproduces the result
    ss = np.random.SeedSequence(5)
    r1 = nsga2.nsga2_candidates(Recorder(anchors[:1]), 1, N, pop_size=6, generations=1,
                                setup_seeds=[ss])
    r2 = nsga2.nsga2_candidates(Recorder(anchors[:1]), 1, N, pop_size=6, generations=1,
                                setup_seeds=[ss])
    _assert_identical(r1, r2)


def test_two_objectives_and_padding_helper():
    anchors = _anchors(2, n=2, t=0.8)
    recorder = Recorder(anchors)
    result = nsga2.nsga2_candidates(recorder, 2, 2, pop_size=5, generations=2)
    assert result.calls == 3
    _assert_on_simplex(result.weights[result.valid])

    rows = [np.array([[1.0, 0.0], [0.5, 0.5]]), np.array([[0.2, 0.8]]), np.empty((0, 2))]
    batch, counts = nsga2._stack_padded(rows, 2)
    assert batch.shape == (3, 2, 2)
    np.testing.assert_array_equal(counts, [2, 1, 0])
    np.testing.assert_array_equal(batch[1], [[0.2, 0.8], [0.2, 0.8]])
    np.testing.assert_array_equal(batch[2], [[0.5, 0.5], [0.5, 0.5]])


def test_simplex_repair():
    x = np.array([[0.0, 0.0, 0.0], [2.0, 1.0, 1.0], [-0.5, 0.5, 0.0]])
    w = nsga2.to_simplex(x)
    np.testing.assert_allclose(w, [[1 / 3, 1 / 3, 1 / 3], [0.5, 0.25, 0.25], [0.0, 1.0, 0.0]])
    assert not np.any(np.signbit(w))
    np.testing.assert_array_equal(nsga2.SimplexRepair()._do(None, x), w)


def test_hypervolume_known_values():
    costs = np.array([[0.0, 1.0], [1.0, 0.0], [0.5, 0.5], [0.9, 0.9]])
    ref = np.array([2.0, 2.0])
    # [0,2]x[1,2] and [1,2]x[0,2] cover 3; (0.5, 0.5) adds [0.5,1]^2 and hides (0.9, 0.9)
    assert nsga2.hypervolume(costs, ref) == pytest.approx(3.25)
    valid = np.array([True, True, False, True])  # without (0.5, 0.5), (0.9, 0.9) adds 0.1^2
    assert nsga2.hypervolume(costs, ref, valid=valid) == pytest.approx(3.01)
    assert nsga2.hypervolume(costs, ref, valid=np.zeros(4, dtype=bool)) == 0.0
    assert nsga2.hypervolume(np.array([[3.0, 0.0]]), ref) == 0.0  # beyond the reference


def test_reference_point():
    a = np.array([[0.0, 4.0], [2.0, 1.0]])
    b = np.array([[[1.0, 10.0], [5.0, 0.5]]])  # (1, 2, N): leading setup axis allowed
    ref = nsga2.reference_point([a, b])
    np.testing.assert_allclose(ref, [5.0 + 0.5, 10.0 + 0.1 * 9.5])
    ref_masked = nsga2.reference_point([a, b], [None, np.array([[True, False]])])
    np.testing.assert_allclose(ref_masked, [2.0 + 0.2, 10.0 + 0.1 * 9.0])
    np.testing.assert_allclose(nsga2.reference_point([np.array([[3.0, 0.0]])]), [3.3, 0.1])
    for costs in (a, b[0]):
        assert np.all(costs < ref)


def _ok_eval(weights):
    return np.zeros_like(weights)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"evaluate": None}, "evaluate must be callable"),
        ({"n_setups": 0}, "n_setups must be an integer >= 1"),
        ({"n_setups": 1.5}, "n_setups must be an integer >= 1"),
        ({"n_objectives": 1}, "n_objectives must be an integer >= 2"),
        ({"n_objectives": True}, "n_objectives must be an integer >= 2"),
        ({"pop_size": 4.0}, "pop_size must be an integer"),
        ({"pop_size": 3}, r"pop_size must be an integer >= n_objectives \+ 1 = 4"),
        ({"generations": -1}, "generations must be an integer >= 0"),
        ({"seed": -1}, "seed must be an integer >= 0"),
        ({"seed": 1.0}, "seed must be an integer >= 0"),
        ({"setup_seeds": [1]}, r"one seed per setup \(n_setups=2\), got 1"),
        ({"setup_seeds": 5}, "setup_seeds must be None or a sequence"),
        ({"setup_seeds": [1, -2]}, r"setup_seeds\[1\] must be an integer >= 0"),
        ({"evaluate": lambda w: w[:, :, :2]}, r"shape \(2, 4, 3\)"),
        ({"evaluate": lambda w: np.full(w.shape, np.nan)}, "non-finite costs"),
        ({"evaluate": lambda w: np.full(w.shape, "x")}, "numeric array"),
    ],
)
def test_bad_arguments_raise(kwargs, match):
    args = {"evaluate": _ok_eval, "n_setups": 2, "n_objectives": 3, "pop_size": 4,
            "generations": 1}
    args.update(kwargs)
    evaluate = args.pop("evaluate")
    n_setups = args.pop("n_setups")
    n_objectives = args.pop("n_objectives")
    with pytest.raises(ValueError, match=match):
        nsga2.nsga2_candidates(evaluate, n_setups, n_objectives, **args)


def test_bad_hypervolume_arguments_raise():
    costs = np.array([[0.0, 1.0], [1.0, 0.0]])
    with pytest.raises(ValueError, match=r"costs must have shape \(P, N\)"):
        nsga2.hypervolume(costs[0], np.ones(2))
    with pytest.raises(ValueError, match=r"reference must have shape \(2,\)"):
        nsga2.hypervolume(costs, np.ones(3))
    with pytest.raises(ValueError, match="reference must be finite"):
        nsga2.hypervolume(costs, np.array([np.inf, 1.0]))
    with pytest.raises(ValueError, match=r"valid must have shape \(2,\)"):
        nsga2.hypervolume(costs, np.ones(2), valid=np.ones(3, dtype=bool))
    with pytest.raises(ValueError, match="boolean"):
        nsga2.hypervolume(costs, np.ones(2), valid=np.ones(2))
    with pytest.raises(ValueError, match="finite on valid rows"):
        nsga2.hypervolume(np.array([[np.nan, 1.0]]), np.ones(2) * 2)
    with pytest.raises(ValueError, match="at least one array"):
        nsga2.reference_point([])
    with pytest.raises(ValueError, match="sequence of arrays"):
        nsga2.reference_point(costs)
    with pytest.raises(ValueError, match="expected N=2"):
        nsga2.reference_point([costs, np.ones((2, 3))])
    with pytest.raises(ValueError, match="margin must be a finite number > 0"):
        nsga2.reference_point([costs], margin=0.0)
    with pytest.raises(ValueError, match="no valid row"):
        nsga2.reference_point([costs], [np.zeros(2, dtype=bool)])
    with pytest.raises(ValueError, match="setup must be an integer >= 0"):
        nsga2.setup_seed_sequence(0, -1)


def _moes_problem():
    maps = np.random.default_rng(4).uniform(0.1, 1.0, size=(3, 3, 12, 12))
    return es.make_problem(maps, np.ones((1, 3), bool), 0.3, K=4, T=15, seeds=[5, 6, 7])


def test_combine_with_nsga2_candidates_is_seeded_and_batch_invariant():
    """``combine.candidates = nsga2`` through the engine: every candidate on the simplex, the
    TOPSIS choice among them; the same seed gives the same front; a setup alone == in a batch."""
    p = _moes_problem()
    solver = es.SolverSettings(iterations=8)
    settings = CombineSettings(candidates="nsga2", pop_size=6, generations=2)
    combined, res = combine(p, settings, solver=solver)
    assert res.candidates.shape[0] == 3 and res.valid.any(1).all()
    w = res.candidates[res.valid]
    np.testing.assert_allclose(w.sum(-1), 1.0, rtol=1e-12)
    for s in range(3):
        np.testing.assert_array_equal(res.chosen[s], res.candidates[s, res.chosen_index[s]])
    torch.testing.assert_close(combined.combine_weights,
                               torch.as_tensor(res.chosen, dtype=combined.dtype))
    _, again = combine(p, settings, solver=solver)
    np.testing.assert_array_equal(again.costs, res.costs)
    _, other = combine(p, settings, solver=es.SolverSettings(iterations=8, seed=1))
    assert not np.array_equal(other.candidates, res.candidates, equal_nan=True)
    _, alone = combine(p.select([1]), settings, solver=solver)
    n = int(alone.valid[0].sum())
    np.testing.assert_allclose(alone.costs[0, :n], res.costs[1, :n], rtol=1e-6)
    np.testing.assert_array_equal(alone.candidates[0, :n], res.candidates[1, :n])
