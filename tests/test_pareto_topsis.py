"""Tests for the MO-ES candidate weights, the Pareto filter and TOPSIS (SPEC section 6)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ergosense.combine.pareto import dirichlet_weights, pareto_mask, simplex_lattice
from ergosense.combine.topsis import select_weights, topsis_closeness, topsis_select

# ---------------------------------------------------------------------------------------------
# Independent pure-Python references (plain loops, no NumPy vectorisation)
# ---------------------------------------------------------------------------------------------


def brute_pareto(points):
    """O(n^2) double loop: True where no other point is <= everywhere and < somewhere."""
    out = []
    for i, pi in enumerate(points):
        dominated = False
        for j, pj in enumerate(points):
            if i == j:
                continue
            if all(a <= b for a, b in zip(pj, pi, strict=True)) and any(
                a < b for a, b in zip(pj, pi, strict=True)
            ):
                dominated = True
                break
        out.append(not dominated)
    return out


def loop_topsis(rows, weights=None):
    """Hand-written TOPSIS (Hwang & Yoon 1981), all criteria costs, same conventions as the lib.

    Zero column -> r = 0; S+ + S- == 0 -> closeness 1.
    """
    p = len(rows)
    n = len(rows[0])
    if weights is None:
        weights = [1.0] * n
    total = sum(weights)
    w = [wj / total for wj in weights]
    norms = []
    for j in range(n):
        s = 0.0
        for i in range(p):
            s += rows[i][j] * rows[i][j]
        norms.append(math.sqrt(s))
    v = [[0.0] * n for _ in range(p)]
    for i in range(p):
        for j in range(n):
            r = rows[i][j] / norms[j] if norms[j] > 0 else 0.0
            v[i][j] = w[j] * r
    best = [min(v[i][j] for i in range(p)) for j in range(n)]
    worst = [max(v[i][j] for i in range(p)) for j in range(n)]
    out = []
    for i in range(p):
        sp = math.sqrt(sum((v[i][j] - best[j]) ** 2 for j in range(n)))
        sm = math.sqrt(sum((v[i][j] - worst[j]) ** 2 for j in range(n)))
        out.append(sm / (sp + sm) if sp + sm > 0 else 1.0)
    return out


# ---------------------------------------------------------------------------------------------
# simplex_lattice
# ---------------------------------------------------------------------------------------------


def test_simplex_lattice_n3_quarter():
    w = simplex_lattice(3, 0.25)
    assert w.shape == (15, 3)
    assert w.dtype == np.float64
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-15)
    assert np.all(w >= 0)
    np.testing.assert_allclose(w * 4, np.round(w * 4), atol=1e-12)  # multiples of the step
    assert len({tuple(r) for r in np.round(w * 4).astype(int)}) == 15  # all distinct
    rows = {tuple(r) for r in w}
    for e in np.eye(3):
        assert tuple(e) in rows
    # documented order: descending lexicographic -> first e_1, last e_N
    np.testing.assert_array_equal(w[0], [1, 0, 0])
    np.testing.assert_array_equal(w[-1], [0, 0, 1])
    np.testing.assert_array_equal(w, simplex_lattice(3, 0.25))


@pytest.mark.parametrize(
    ("n", "step"), [(1, 0.5), (2, 0.1), (3, 1.0), (4, 0.2), (3, 1 / 3), (5, 0.25)]
)
def test_simplex_lattice_counts(n, step):
    m = round(1 / step)
    w = simplex_lattice(n, step)
    assert w.shape == (math.comb(m + n - 1, n - 1), n)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)
    keys = [tuple(r) for r in np.round(w * m).astype(int)]
    assert keys == sorted(keys, reverse=True)


@pytest.mark.parametrize("step", [0.3, 0.0, -0.25, 1.5, float("nan"), float("inf"), "x", 0.2501])
def test_simplex_lattice_bad_step(step):
    with pytest.raises(ValueError, match="step"):
        simplex_lattice(3, step)


@pytest.mark.parametrize("n", [0, -1, 2.0, True])
def test_simplex_lattice_bad_n(n):
    with pytest.raises(ValueError, match="n_objectives"):
        simplex_lattice(n, 0.5)


# ---------------------------------------------------------------------------------------------
# dirichlet_weights
# ---------------------------------------------------------------------------------------------


def test_dirichlet_reproducible_on_simplex_with_vertices():
    a = dirichlet_weights(3, 20, seed=7)
    b = dirichlet_weights(3, 20, seed=7)
    c = dirichlet_weights(3, 20, seed=8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[3:], c[3:])
    assert a.shape == (20, 3) and a.dtype == np.float64
    assert np.all(a >= 0)
    np.testing.assert_allclose(a.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(a[:3], np.eye(3))
    np.testing.assert_array_equal(a[:3], c[:3])
    # the sampled part is exactly numpy's seeded Dirichlet draw
    np.testing.assert_array_equal(a[3:], np.random.default_rng(7).dirichlet(np.ones(3), size=17))


def test_dirichlet_options():
    w = dirichlet_weights(4, 10, seed=0, alpha=[0.5, 1.0, 2.0, 4.0], include_vertices=False)
    assert w.shape == (10, 4)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)
    assert not np.any(np.all(np.isin(w, [0.0, 1.0]), axis=1))  # no vertex rows
    assert dirichlet_weights(2, 2, seed=1).tolist() == [[1.0, 0.0], [0.0, 1.0]]


def test_dirichlet_errors():
    with pytest.raises(ValueError, match="count"):
        dirichlet_weights(3, 2, seed=0)
    with pytest.raises(ValueError, match="count"):
        dirichlet_weights(3, 0, seed=0, include_vertices=False)
    with pytest.raises(ValueError, match="alpha"):
        dirichlet_weights(3, 5, seed=0, alpha=-1.0)
    with pytest.raises(ValueError, match="alpha"):
        dirichlet_weights(3, 5, seed=0, alpha=[1.0, 1.0])


# ---------------------------------------------------------------------------------------------
# pareto_mask
# ---------------------------------------------------------------------------------------------


def test_pareto_textbook_2d():
    # (1,5) (2,3) (4,1) form the staircase front; (3,4) is dominated by (2,3), (5,5) by all;
    # (2,3) appears twice: duplicates do not dominate each other, both kept; (2,4) is dominated
    # by (2,3) (equal in x, strictly better in y).
    pts = np.array([[1, 5], [2, 3], [3, 4], [4, 1], [5, 5], [2, 3], [2, 4]], dtype=float)
    np.testing.assert_array_equal(pareto_mask(pts), [True, True, False, True, False, True, False])


@pytest.mark.parametrize("seed", range(12))
def test_pareto_matches_brute_force_with_ties(seed):
    rng = np.random.default_rng(seed)
    p = int(rng.integers(1, 60))
    n = int(rng.integers(1, 5))
    pts = rng.integers(0, 4, size=(p, n)).astype(float)  # small ints: ties and duplicates
    assert pareto_mask(pts).tolist() == brute_pareto(pts.tolist())


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.integers(-3, 3), min_size=3, max_size=3), min_size=1, max_size=25))
def test_pareto_brute_force_hypothesis(points):
    assert pareto_mask(np.array(points, dtype=float)).tolist() == brute_pareto(points)


@pytest.mark.parametrize("seed", range(5))
def test_pareto_batched_with_padding(seed):
    rng = np.random.default_rng(100 + seed)
    batch, p_max, n = 7, 30, 3
    costs = rng.integers(0, 5, size=(batch, p_max, n)).astype(float)
    valid = rng.random((batch, p_max)) < 0.6  # scattered padding, not only at the end
    valid[0] = False  # a setup with no valid candidate
    valid[1] = True
    # padded slots hold garbage that would dominate everything, or NaN
    garbage = np.where(rng.random((batch, p_max, 1)) < 0.5, -1000.0, np.nan)
    costs = np.where(valid[..., None], costs, garbage)
    mask = pareto_mask(costs, valid)
    assert mask.shape == (batch, p_max)
    assert not np.any(mask & ~valid)
    for b in range(batch):
        idx = np.flatnonzero(valid[b])
        expected = np.zeros(p_max, dtype=bool)
        expected[idx] = brute_pareto(costs[b, idx].tolist()) if idx.size else []
        np.testing.assert_array_equal(mask[b], expected)
        np.testing.assert_array_equal(mask[b][idx], pareto_mask(costs[b, idx]))
    # extra leading axes broadcast the same way
    mask4 = pareto_mask(costs.reshape(1, batch, p_max, n), valid.reshape(1, batch, p_max))
    np.testing.assert_array_equal(mask4[0], mask)


def test_pareto_errors():
    with pytest.raises(ValueError, match="NaN"):
        pareto_mask(np.array([[1.0, np.nan], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="shape"):
        pareto_mask(np.array([1.0, 2.0]))
    with pytest.raises(ValueError, match="valid"):
        pareto_mask(np.zeros((4, 2)), valid=np.ones(3, dtype=bool))
    with pytest.raises(ValueError, match="valid"):
        pareto_mask(np.zeros((4, 2)), valid=np.array([0, 1, 2, 3]))


# ---------------------------------------------------------------------------------------------
# TOPSIS
# ---------------------------------------------------------------------------------------------


def test_topsis_fighter_aircraft_published():
    # Hwang & Yoon (1981), "Multiple Attribute Decision Making", fighter-aircraft example.
    # Criteria: max speed (Mach), ferry range (NM), max payload (lb), acquisition cost ($M),
    # reliability, maneuverability (the last two from a linguistic scale). Only cost (col. 4)
    # is a cost criterion, the rest are benefits; weights w = (0.2, 0.1, 0.1, 0.1, 0.2, 0.3).
    # Published relative closeness C* = 0.643, 0.268, 0.613, 0.312; ranking A1 > A3 > A4 > A2.
    # Conversion to all-cost form: negate each benefit column. For y = -x the normalised value is
    # -r, the weighted value -v, and min(-v) = -max(v), max(-v) = -min(v): every distance to the
    # ideal best/worst is unchanged, hence the closeness is exactly the benefit-form value.
    x = np.array(
        [
            [2.0, 1500, 20000, 5.5, 5, 9],
            [2.5, 2700, 18000, 6.5, 3, 5],
            [1.8, 2000, 21000, 4.5, 7, 7],
            [2.2, 1800, 20000, 5.0, 5, 5],
        ]
    )
    sign = np.array([-1, -1, -1, 1, -1, -1])
    w = [0.2, 0.1, 0.1, 0.1, 0.2, 0.3]
    c = topsis_closeness(x * sign, criteria_weights=w)
    # The book rounds intermediate values to 4 decimals (full precision gives 0.6136 for A3),
    # so agreement is to within 1e-3, and the ranking is identical.
    np.testing.assert_allclose(c, [0.643, 0.268, 0.613, 0.312], rtol=0, atol=1e-3)
    assert list(np.argsort(-c)) == [0, 2, 3, 1]
    idx, c2 = topsis_select(x * sign, criteria_weights=w)
    assert int(idx) == 0
    np.testing.assert_array_equal(c, c2)
    np.testing.assert_allclose(c, loop_topsis((x * sign).tolist(), w), rtol=0, atol=1e-14)


def test_topsis_hand_worked_2x2():
    # costs (3,4) and (4,3), equal weights 1/2. Column norms are 5, so
    # v = [[0.3, 0.4], [0.4, 0.3]], best = (0.3, 0.3), worst = (0.4, 0.4);
    # S+ = 0.1 and S- = 0.1 for both -> C = 0.5 each, a tie -> index 0.
    costs = np.array([[3.0, 4.0], [4.0, 3.0]])
    idx, c = topsis_select(costs)
    np.testing.assert_allclose(c, [0.5, 0.5], atol=1e-15)
    assert int(idx) == 0
    idx_rev, _ = topsis_select(costs[::-1])
    assert int(idx_rev) == 0


@pytest.mark.parametrize("seed", range(10))
def test_topsis_matches_loop_reference(seed):
    rng = np.random.default_rng(seed)
    p = int(rng.integers(2, 25))
    n = int(rng.integers(1, 5))
    costs = rng.uniform(-2.0, 10.0, size=(p, n))
    if seed % 3 == 0:
        costs = np.round(costs)  # ties and duplicates
    w = rng.uniform(0.0, 1.0, size=n) if seed % 2 else None
    got = topsis_closeness(costs, criteria_weights=w)
    ref = loop_topsis(costs.tolist(), None if w is None else w.tolist())
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)
    assert np.all((got >= 0) & (got <= 1))


def test_topsis_analytic_facts():
    rng = np.random.default_rng(3)
    costs = rng.uniform(1.0, 5.0, size=(8, 3))
    costs[2] = costs.min(axis=0)  # ideal point: C = 1
    costs[5] = costs.max(axis=0)  # anti-ideal point: C = 0
    c = topsis_closeness(costs)
    assert c[2] == pytest.approx(1.0, abs=1e-15)
    assert c[5] == pytest.approx(0.0, abs=1e-15)
    assert int(topsis_select(costs)[0]) == 2
    # per-column positive scaling does not change vector-normalised TOPSIS
    np.testing.assert_allclose(topsis_closeness(costs * [1e-3, 7.0, 1e6]), c, atol=1e-13)
    # row permutation is equivariant
    perm = rng.permutation(8)
    np.testing.assert_allclose(topsis_closeness(costs[perm]), c[perm], atol=1e-15)
    # huge magnitudes do not overflow
    np.testing.assert_allclose(topsis_closeness(costs * 1e300), c, atol=1e-13)


def test_topsis_all_identical_gives_one():
    costs = np.tile([2.0, 3.0, 0.0], (4, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        idx, c = topsis_select(costs)
    np.testing.assert_array_equal(c, 1.0)
    assert int(idx) == 0


def test_topsis_zero_column_no_warning_and_ignored():
    rng = np.random.default_rng(5)
    costs = rng.uniform(0.0, 3.0, size=(6, 3))
    costs[:, 1] = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        c = topsis_closeness(costs)
    # a zero column adds 0 to both distances; dropping it (and rescaling the equal weights,
    # which scales S+ and S- alike) leaves the closeness unchanged
    np.testing.assert_allclose(c, topsis_closeness(costs[:, [0, 2]]), atol=1e-14)
    # a column that is zero only on valid rows is also "no information"
    valid = np.ones(6, dtype=bool)
    valid[4] = False
    costs2 = costs.copy()
    costs2[4, 1] = 9.0
    np.testing.assert_allclose(
        topsis_closeness(costs2, valid=valid)[valid],
        topsis_closeness(costs[valid][:, [0, 2]]),
        atol=1e-14,
    )


@pytest.mark.parametrize("seed", range(40))
def test_dominated_alternative_never_wins(seed):
    rng = np.random.default_rng(1000 + seed)
    p = int(rng.integers(2, 30))
    n = int(rng.integers(1, 5))
    if seed % 2:
        costs = rng.integers(0, 5, size=(p, n)).astype(float)
    else:
        costs = rng.uniform(0.0, 1.0, size=(p, n))
    w = rng.uniform(0.05, 1.0, size=n)
    idx, c = topsis_select(costs, criteria_weights=w)
    front = brute_pareto(costs.tolist())
    assert front[int(idx)]
    # stronger: a dominating alternative always has strictly higher closeness
    for i in range(p):
        for j in range(p):
            if np.all(costs[j] <= costs[i]) and np.any(costs[j] < costs[i]):
                assert c[j] > c[i]


@pytest.mark.parametrize("n", [2, 3, 4])
def test_mirror_symmetric_set_symmetric_closeness(n):
    rng = np.random.default_rng(n)
    half = rng.uniform(0.5, 4.0, size=(7, n))
    costs = np.concatenate([half, half[:, ::-1]], axis=0)  # invariant under reversing criteria
    c = topsis_closeness(costs)
    np.testing.assert_allclose(c[:7], c[7:], rtol=0, atol=1e-14)
    # with equal weights, permuting the criteria never changes the closeness
    np.testing.assert_allclose(topsis_closeness(costs[:, ::-1]), c, atol=1e-14)
    # a mirror pair that wins ties -> the lower index is chosen
    pair = np.array([[1.0, 2.0] + [1.5] * (n - 2), [2.0, 1.0] + [1.5] * (n - 2)])
    assert int(topsis_select(pair)[0]) == 0


@pytest.mark.parametrize("seed", range(4))
def test_topsis_padding_batched_equals_per_setup(seed):
    rng = np.random.default_rng(50 + seed)
    batch, p_max, n = 5, 12, 3
    costs = rng.uniform(0.0, 6.0, size=(batch, p_max, n))
    valid = rng.random((batch, p_max)) < 0.7
    valid[:, 0] = True
    garbage = np.where(rng.random((batch, p_max, 1)) < 0.5, 1e9, np.nan)
    costs = np.where(valid[..., None], costs, garbage)
    w = [0.5, 0.2, 0.3]
    idx, c = topsis_select(costs, criteria_weights=w, valid=valid)
    assert idx.shape == (batch,) and c.shape == (batch, p_max)
    assert np.all(np.isnan(c[~valid])) and not np.any(np.isnan(c[valid]))
    for b in range(batch):
        sub = costs[b, valid[b]]
        ib, cb = topsis_select(sub, criteria_weights=w)
        np.testing.assert_allclose(c[b, valid[b]], cb, rtol=0, atol=1e-15)
        np.testing.assert_allclose(cb, loop_topsis(sub.tolist(), w), atol=1e-12)
        assert int(idx[b]) == int(np.flatnonzero(valid[b])[int(ib)])


def test_topsis_errors():
    costs = np.ones((3, 2))
    for bad in ([1.0, -0.1], [1.0, 2.0, 3.0], [0.0, 0.0], [np.nan, 1.0]):
        with pytest.raises(ValueError, match="criteria_weights"):
            topsis_closeness(costs, criteria_weights=bad)
    with pytest.raises(ValueError, match="inf"):
        topsis_closeness(np.array([[1.0, np.inf], [1.0, 1.0]]))
    with pytest.raises(ValueError, match="NaN"):
        topsis_closeness(np.array([[1.0, np.nan], [1.0, 1.0]]))
    empty = np.zeros((2, 3), dtype=bool)
    empty[0] = True
    c = topsis_closeness(np.ones((2, 3, 2)), valid=empty)
    assert np.all(np.isnan(c[1]))
    with pytest.raises(ValueError, match="no valid candidate"):
        topsis_select(np.ones((2, 3, 2)), valid=empty)


# ---------------------------------------------------------------------------------------------
# select_weights
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("per_setup_weights", [False, True])
def test_select_weights_batched(per_setup_weights):
    rng = np.random.default_rng(9)
    weights = simplex_lattice(3, 0.25)  # (15, 3)
    p = weights.shape[0]
    batch = 4
    costs = rng.integers(1, 6, size=(batch, p, 3)).astype(float)
    valid = rng.random((batch, p)) < 0.8
    valid[:, 0] = True
    costs = np.where(valid[..., None], costs, np.nan)
    wts = np.broadcast_to(weights, (batch, p, 3)).copy() if per_setup_weights else weights
    out = select_weights(wts, costs, valid=valid)
    assert set(out) == {"chosen", "chosen_index", "pareto", "closeness"}
    assert out["chosen"].shape == (batch, 3) and out["chosen_index"].shape == (batch,)
    np.testing.assert_array_equal(out["pareto"], pareto_mask(costs, valid))
    assert np.all(np.isnan(out["closeness"][~out["pareto"]]))
    for b in range(batch):
        k = int(out["chosen_index"][b])
        assert out["pareto"][b, k]
        np.testing.assert_array_equal(out["chosen"][b], weights[k])
        front = np.flatnonzero(out["pareto"][b])
        ref = loop_topsis(costs[b, front].tolist())
        np.testing.assert_allclose(out["closeness"][b, front], ref, atol=1e-12)
        best = max(ref)
        first = next(i for i, r in enumerate(ref) if r >= best - 1e-12 * best)
        assert k == front[first]


def test_select_weights_unbatched_and_errors():
    weights = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0], [0.25, 0.75]])
    # (3, 3) is dominated by (1.5, 1.5). Among the front, column norms are sqrt(34.25), and the
    # balanced point has C = 0.625 against 0.5 for the two extremes.
    costs = np.array([[0.0, 4.0], [1.5, 1.5], [4.0, 0.0], [3.0, 3.0]])
    out = select_weights(weights, costs)
    np.testing.assert_array_equal(out["pareto"], [True, True, True, False])
    assert int(out["chosen_index"]) == 1  # the balanced point is closest to the ideal
    np.testing.assert_array_equal(out["chosen"], [0.5, 0.5])
    np.testing.assert_allclose(out["closeness"][:3], [0.5, 0.625, 0.5], atol=1e-12)
    assert np.isnan(out["closeness"][3])
    # the symmetric staircase (0,4), (2,2), (4,0) ties at C = 0.5: lowest index wins
    tie = select_weights(weights, np.array([[0.0, 4.0], [2.0, 2.0], [4.0, 0.0], [3.0, 3.0]]))
    np.testing.assert_allclose(tie["closeness"][:3], 0.5, atol=1e-12)
    assert int(tie["chosen_index"]) == 0
    with pytest.raises(ValueError, match="weights"):
        select_weights(weights[:3], costs)
    with pytest.raises(ValueError, match="weights"):
        select_weights(np.ones((3, 4, 2)), np.ones((2, 4, 2)))
