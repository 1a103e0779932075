"""The sample choosers' loops against straightforward references of the same rules: systematic
rounding's slot placement and ``uniform``'s rotation continued across mission rounds give the
same samples on random cases (ties, empty scores, heterogeneous teams, infeasible pasts)."""

from __future__ import annotations

import numpy as np
import pytest

from ergosense.sampling.baselines import _continued_sensors, rotation_counts
from ergosense.sampling.projection import project_one, project_one_shared
from ergosense.sampling.systematic import _systematic_one, slot_weights


def _systematic_reference(score, onboard, n, exclusive, moved=None):
    """Systematic rounding of one setup, written plainly: every target scans all slots.
    ``moved[0]`` counts the targets that did not get their preferred slot."""
    M, T, N = score.shape
    w, can, q = slot_weights(score, onboard, n)  # the weights and quotas: not what is checked
    targets = []
    for i in np.flatnonzero(q):
        wi = np.where(can[:, i], w[:, i], 0.0)
        if wi.sum() <= 0:
            wi = can[:, i].astype(np.float64)
        cum = np.cumsum(wi) / wi.sum() * q[i]
        marks = np.arange(q[i]) + 0.5
        targets += [(float(mk / q[i]), int(i), int(sl))
                    for mk, sl in zip(marks, np.searchsorted(cum, marks), strict=True)]
    taken = np.zeros((T * M, N), dtype=bool)
    busy = np.zeros(T * M, dtype=bool)
    for _, i, slot in sorted(targets):
        cand = np.flatnonzero(can[:, i] & ~taken[:, i] & (~busy if exclusive else True))
        if cand.size == 0:
            continue
        best = cand[np.argmin(np.abs(cand - slot) * 2 + (cand < slot))]
        if moved is not None and best != slot:
            moved[0] += 1
        taken[best, i] = busy[best] = True
    out = taken.reshape(T, M, N).transpose(1, 0, 2)
    short = n - int(out.sum())
    if short > 0:
        free_score = np.where(onboard[:, None, :] & ~out, score, -np.inf)
        if exclusive:
            free_score = np.where(out.any(-1, keepdims=True), -np.inf, free_score)
        out = out | (project_one(free_score, short, None) if exclusive
                     else project_one_shared(free_score, short, None))
    return out


def _continued_reference(masks, times, past, rejected):
    """``uniform``'s continued rotation, written plainly: Hall's condition recomputed over every
    sensor set at every choice. ``rejected[0]`` counts the choices the condition turned down."""
    n_round = sum(len(t) for t in times)
    target = rotation_counts(masks, n_round + int(past.sum())) - past
    left = target.astype(np.float64)
    scale = np.maximum(target, 1).astype(np.float64)
    slots_left = np.array([len(t) for t in times], dtype=np.float64)
    codes = np.arange(1, 2 ** masks.shape[1])
    inc = ((codes[:, None] >> np.arange(masks.shape[1])) & 1).astype(np.float64)
    carriers = (inc @ masks.T.astype(np.float64) > 0).astype(np.float64)

    def feasible():
        return bool(np.all(inc @ np.maximum(left, 0) <= carriers @ slots_left + 1e-9))

    check = not masks.all() and target.min() >= 0 and feasible()
    sensors = [np.empty(len(t), dtype=np.int64) for t in times]
    for _, a, j in sorted((int(t), a, j) for a, ts in enumerate(times) for j, t in enumerate(ts)):
        onboard = np.flatnonzero(masks[a])
        order = onboard[np.argsort(-(left[onboard] / scale[onboard]), kind="stable")]
        slots_left[a] -= 1
        for i in order:
            left[i] -= 1
            if not check or feasible():
                break
            left[i] += 1
            rejected[0] += 1
        else:
            i = order[0]
            left[i] -= 1
        sensors[a][j] = i
    return sensors


@pytest.mark.parametrize("exclusive", [True, False])
def test_systematic_placement_equals_the_reference(exclusive):
    rng = np.random.default_rng(5)
    moved = [0]
    for trial in range(400):
        M, T, N = int(rng.integers(1, 7)), int(rng.integers(1, 40)), int(rng.integers(1, 4))
        onboard = rng.random((M, N)) < 0.7
        onboard[rng.integers(M), rng.integers(N)] = True
        score = rng.random((M, T, N))
        if trial % 4 == 1:
            score = np.round(score, 1)  # ties
        elif trial % 4 == 2:
            score[:] = 0.0  # no relaxed mass at all
        elif trial % 4 == 3:
            score = score ** 8  # peaked: many targets want the same slots
        capacity = int((onboard.any(1) if exclusive else onboard.sum(1)).sum() * T)
        n = int(rng.integers(0, capacity + 1))
        got = _systematic_one(score, onboard, n, exclusive)
        want = _systematic_reference(score, onboard, n, exclusive, moved)
        assert got.dtype == want.dtype and got.shape == want.shape
        np.testing.assert_array_equal(got, want, err_msg=f"trial {trial}")
        assert got.sum() == n
    assert moved[0] > 0  # some targets took the nearest free slot: the scan is covered


def test_systematic_rounding_of_a_team_carrying_nothing_takes_no_sample():
    """(``make_problem`` refuses such a team; the quotas of nothing divide 0 by 0.)"""
    with np.errstate(invalid="ignore"):
        out = _systematic_one(np.ones((2, 5, 3)), np.zeros((2, 3), dtype=bool), 0, True)
    assert out.shape == (2, 5, 3) and not out.any()


def test_continued_rotation_equals_the_reference():
    rng = np.random.default_rng(11)
    rejected = [0]
    for trial in range(1500):
        M, N, T = int(rng.integers(1, 9)), int(rng.integers(1, 5)), int(rng.integers(1, 80))
        masks = rng.random((M, N)) < (0.4, 0.7, 1.0)[trial % 3]
        masks[np.arange(M), rng.integers(N, size=M)] = True  # every agent carries a sensor
        times = [np.sort(rng.choice(T, size=int(rng.integers(0, T // 3 + 2)) % (T + 1),
                                    replace=False)) for _ in range(M)]
        past = np.zeros(N, dtype=np.int64) if trial % 4 == 0 else rng.integers(0, 5, size=N)
        got = _continued_sensors(masks, times, past)
        want = _continued_reference(masks, times, past, rejected)
        assert len(got) == len(want)
        for g, w in zip(got, want, strict=True):
            assert g.dtype == w.dtype
            np.testing.assert_array_equal(g, w, err_msg=f"trial {trial}")
    assert rejected[0] > 0  # Hall's condition changed some choices: that path is covered
