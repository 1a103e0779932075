"""Baseline trajectories (lawnmower sweep, random waypoints) and uniformly random samples."""

import math

import numpy as np
import pytest
import torch
from scipy.stats import chi2

from ergosense.paths import lawnmower_paths, random_waypoint_paths, strip_bounds
from ergosense.sampling.random import random_samples

TOL = 1e-9
M_PAD = 6


def _batch(team_sizes, lengths=(1.0, 1.0), seed=0, M=M_PAD):
    """Random starts ``(S, M, 2)`` (some on the border or a corner) and the agent mask."""
    rng = np.random.default_rng(seed)
    S = len(team_sizes)
    starts = rng.uniform(0, 1, size=(S, M, 2)) * np.array(lengths)
    starts[0, 0] = (0.0, 0.0)
    starts[-1, 0] = lengths
    starts[S // 2, 0, 0] = lengths[0]
    mask = np.arange(M)[None] < np.array(team_sizes)[:, None]
    return torch.tensor(starts, dtype=torch.float64), torch.tensor(mask)


def _steps(x):
    return (x[:, :, 1:] - x[:, :, :-1]).norm(dim=-1)


def _check_valid(x, starts, mask, step, lengths, T):
    S, M, _ = starts.shape
    assert x.shape == (S, M, T, 2) and x.dtype == starts.dtype
    assert torch.equal(x[:, :, 0], starts)  # x_0 is the start
    assert bool((_steps(x) <= step + TOL).all())
    hi = torch.tensor(lengths, dtype=x.dtype)
    assert bool((x >= -TOL).all()) and bool((x <= hi + TOL).all())
    padded = ~mask
    assert torch.equal(x[padded], starts[padded].unsqueeze(1).expand(-1, T, -1))


def _short_steps_turn(x, mask, step):
    """A step shorter than the bound turns a corner: its direction differs from a neighbour's."""
    for s, m in zip(*torch.nonzero(mask, as_tuple=True), strict=True):
        d = (x[s, m, 1:] - x[s, m, :-1]).numpy()
        n = np.linalg.norm(d, axis=-1)
        for t in np.flatnonzero(n < step * (1 - 1e-9)):
            if t in (0, len(n) - 1):
                continue
            u = d[t] / max(n[t], 1e-300)
            same_prev = n[t - 1] > 0 and np.allclose(d[t - 1] / n[t - 1], u, atol=1e-9)
            same_next = n[t + 1] > 0 and np.allclose(d[t + 1] / n[t + 1], u, atol=1e-9)
            assert not (same_prev and same_next), (int(s), int(m), int(t))


SPEEDS = [
    (0.1, 0.5),  # h = 0.05: a sweep of many lanes
    (0.002, 0.5),  # h = 0.001: not even one lane within 400 steps
    (0.5, 2.0),  # h = 1: a step is as long as the domain
]


@pytest.mark.parametrize("T", [2, 10, 100, 400])
@pytest.mark.parametrize("dt,u_max", SPEEDS)
@pytest.mark.parametrize("lengths", [(1.0, 1.0), (2.0, 0.5)])
def test_paths_keep_the_speed_bound_and_the_domain(T, dt, u_max, lengths):
    teams = [1, 2, 3, 4, 5, 6]
    starts, mask = _batch(teams, lengths, seed=T)
    step = dt * u_max
    seeds = torch.arange(len(teams))
    for x in (
        lawnmower_paths(starts, mask, T=T, dt=dt, u_max=u_max, lengths=lengths),
        lawnmower_paths(starts, mask, T=T, dt=dt, u_max=u_max, lengths=lengths, max_lanes=1),
        random_waypoint_paths(starts, mask, seeds, T=T, dt=dt, u_max=u_max, lengths=lengths),
    ):
        _check_valid(x, starts, mask, step, lengths, T)
        if step < 0.1:  # (a step longer than a lane may alias with the pattern: a shorter chord)
            _short_steps_turn(x, mask, step)


def test_paths_move_at_the_bound_between_corners():
    starts, mask = _batch([1, 3, 6], seed=1)
    step = 0.01
    for x in (lawnmower_paths(starts, mask, T=400, dt=0.02, u_max=0.5),
              random_waypoint_paths(starts, mask, torch.arange(3), T=400, dt=0.02, u_max=0.5)):
        n = _steps(x)[mask]
        exact = (n - step).abs() <= TOL
        # few corners at this speed: nearly every step is exactly at the bound
        assert exact.double().mean() > 0.9


def test_lawnmower_single_lane_is_retraced_at_the_bound():
    # one agent, one lane at x1 = 0.5 from x2 = 0.25 to 0.75 (margin min(d/2, L2/4) = 0.25);
    # the start is the lane's bottom end, so there is no transit
    starts = torch.tensor([[[0.5, 0.25]]], dtype=torch.float64)
    mask = torch.tensor([[True]])
    T, step = 200, 0.03
    x = lawnmower_paths(starts, mask, T=T, dt=0.1, u_max=0.3, max_lanes=1)
    arc = np.mod(np.arange(T) * step, 1.0)
    expected = 0.25 + np.where(arc <= 0.5, arc, 1.0 - arc)
    np.testing.assert_allclose(x[0, 0, :, 0].numpy(), 0.5, rtol=0, atol=1e-15)
    np.testing.assert_allclose(x[0, 0, :, 1].numpy(), expected, rtol=0, atol=1e-12)


def test_lawnmower_retraces_a_short_pattern():
    starts, mask = _batch([2, 4], seed=3)
    T, dt, u_max = 400, 0.1, 0.5
    x = lawnmower_paths(starts, mask, T=T, dt=dt, u_max=u_max, max_lanes=2)
    _check_valid(x, starts, mask, dt * u_max, (1.0, 1.0), T)
    n = _steps(x)[mask]
    assert bool(((n - dt * u_max).abs() <= TOL).double().mean() > 0.9)
    bounds = strip_bounds(starts, mask)
    for s, m in zip(*torch.nonzero(mask, as_tuple=True), strict=True):
        lo, hi = bounds[s, m].tolist()
        tail = x[s, m, 100:].numpy()  # after any transit
        lanes = np.unique(np.round(tail[:, 0], 9))
        # the sweep runs on two lanes at the centres of the strip's halves, many times over
        assert {round(lo + (hi - lo) / 4, 9), round(lo + 3 * (hi - lo) / 4, 9)} <= set(lanes)
        top = tail[:, 1] > tail[:, 1].max() - 0.05
        assert np.count_nonzero(np.diff(top.astype(int)) == 1) >= 3


@pytest.mark.parametrize("lengths", [(1.0, 1.0), (3.0, 0.5)])
def test_strips_partition_the_domain_in_start_order(lengths):
    teams = [1, 2, 3, 4, 5, 6]
    starts, mask = _batch(teams, lengths, seed=7)
    bounds = strip_bounds(starts, mask, lengths=lengths)
    assert bool(bounds[~mask].isnan().all())
    for s, size in enumerate(teams):
        b = bounds[s, :size].numpy()
        order = np.argsort(starts[s, :size, 0].numpy(), kind="stable")
        b = b[order]  # by rank: consecutive strips from 0 to L1, of equal width
        assert b[0, 0] == 0.0 and b[-1, 1] == lengths[0]
        np.testing.assert_allclose(b[1:, 0], b[:-1, 1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(b[:, 1] - b[:, 0], lengths[0] / size, rtol=1e-12)


@pytest.mark.parametrize("dt,u_max", SPEEDS)
def test_lawnmower_sweeps_stay_in_their_strips(dt, u_max):
    teams = [1, 2, 3, 4, 5, 6]
    lengths = (1.0, 1.0)
    starts, mask = _batch(teams, lengths, seed=11)
    T, step = 400, dt * u_max
    x = lawnmower_paths(starts, mask, T=T, dt=dt, u_max=u_max)
    bounds = strip_bounds(starts, mask)
    for s, m in zip(*torch.nonzero(mask, as_tuple=True), strict=True):
        lo, hi = bounds[s, m].tolist()
        x1, x2 = starts[s, m].tolist()
        farthest = math.hypot(max(x1 - lo, hi - x1), max(x2, 1.0 - x2))
        after = min(T, math.ceil(farthest / step))  # the transit is over by then
        path = x[s, m, after:, 0]
        assert bool((path >= lo - TOL).all()) and bool((path <= hi + TOL).all())


def _pattern_length(p, w, L2):
    d = w / p
    e = min(d / 2, L2 / 4)
    return p * (L2 - 2 * e) + (p - 1) * d


def _transit(start, lo, w, L2, p):
    d = w / p
    e = min(d / 2, L2 / 4)
    corners = [(a, b) for a in (lo + d / 2, lo + w - d / 2) for b in (e, L2 - e)]
    return min(math.dist(start, c) for c in corners)


def test_lawnmower_takes_the_most_lanes_that_fit():
    lengths = (1.0, 1.0)
    starts, mask = _batch([1, 2, 3], lengths, seed=5)
    T, dt, u_max = 300, 0.05, 0.2  # h = 0.01, 2.99 of path: a few lanes, finely sampled
    x = lawnmower_paths(starts, mask, T=T, dt=dt, u_max=u_max)
    avail = dt * u_max * (T - 1)
    bounds = strip_bounds(starts, mask)
    for s, m in zip(*torch.nonzero(mask, as_tuple=True), strict=True):
        lo, hi = bounds[s, m].tolist()
        w, start = hi - lo, starts[s, m].tolist()

        def total(p, lo=lo, w=w, start=start):
            return _transit(start, lo, w, 1.0, p) + _pattern_length(p, w, 1.0)

        p = max([q for q in range(1, 200) if total(q) <= avail], default=1)
        assert total(p + 1) > avail and p >= 2
        # lanes: x1 values held for many steps; equally spaced at the sub-strip centres
        x1, counts = np.unique(np.round(x[s, m, :, 0].numpy(), 9), return_counts=True)
        lanes = x1[counts >= 10]
        np.testing.assert_allclose(lanes, lo + (np.arange(p) + 0.5) * w / p, atol=1e-9)


def test_lawnmower_that_cannot_finish_a_lane_heads_straight_for_it():
    starts = torch.tensor([[[0.9, 0.9], [0.1, 0.6]]], dtype=torch.float64)
    mask = torch.tensor([[True, False]])
    T, step = 50, 0.001
    x = lawnmower_paths(starts, mask, T=T, dt=0.01, u_max=0.1)
    target = np.array([0.5, 0.75])  # the nearest end of the only lane
    direction = (target - np.array([0.9, 0.9])) / np.linalg.norm(target - [0.9, 0.9])
    expected = np.array([0.9, 0.9]) + np.arange(T)[:, None] * step * direction
    np.testing.assert_allclose(x[0, 0].numpy(), expected, rtol=0, atol=1e-12)
    assert torch.equal(x[0, 1], starts[0, 1].expand(T, 2))


@pytest.mark.parametrize("team", [1, 3])
def test_long_lawnmower_run_covers_a_coarse_grid(team):
    starts, mask = _batch([team], seed=13, M=team)
    x = lawnmower_paths(starts, mask, T=400, dt=0.1, u_max=0.5)[mask].reshape(-1, 2).numpy()
    cells = np.minimum((x * 8).astype(int), 7)
    visited = np.zeros((8, 8), dtype=bool)
    visited[cells[:, 0], cells[:, 1]] = True
    assert visited.all()


def test_paths_follow_the_dtype_and_are_padding_and_batch_invariant():
    starts, mask = _batch([2, 5, 3], seed=17)
    seeds = torch.tensor([11, 22, 33])
    kw = {"T": 120, "dt": 0.1, "u_max": 0.5}
    lm = lawnmower_paths(starts, mask, **kw)
    rw = random_waypoint_paths(starts, mask, seeds, **kw)
    for s, size in enumerate([2, 5, 3]):
        alone = starts[s:s + 1, :size]
        one = torch.ones(1, size, dtype=torch.bool)
        assert torch.equal(lawnmower_paths(alone, one, **kw)[0], lm[s, :size])
        assert torch.equal(random_waypoint_paths(alone, one, seeds[s:s + 1], **kw)[0],
                           rw[s, :size])
    x32 = random_waypoint_paths(starts.float(), mask, seeds, **kw)
    assert x32.dtype == torch.float32
    assert bool((_steps(x32) <= 0.05 * (1 + 1e-5)).all())
    assert lawnmower_paths(starts.float(), mask, **kw).dtype == torch.float32


def test_random_waypoints_are_seeded():
    starts, mask = _batch([3, 3], seed=19)
    kw = {"T": 200, "dt": 0.1, "u_max": 0.5}
    a = random_waypoint_paths(starts, mask, [4, 5], **kw)
    assert torch.equal(a, random_waypoint_paths(starts, mask, np.array([4, 5]), **kw))
    b = random_waypoint_paths(starts, mask, [6, 7], **kw)
    assert not torch.equal(a[mask], b[mask])
    # a longer horizon extends the same path
    longer = random_waypoint_paths(starts, mask, [4, 5], **{**kw, "T": 500})
    assert torch.equal(longer[:, :, :200], a)
    # agents of a team differ
    assert not torch.equal(a[0, 0, 1:], a[0, 1, 1:])


def test_random_waypoints_stay_in_the_margin_box_once_inside():
    starts, mask = _batch([4], seed=23, M=4)
    x = random_waypoint_paths(starts, mask, [3], T=400, dt=0.1, u_max=0.5, margin=0.25)
    inside = ((x >= 0.25 - TOL) & (x <= 0.75 + TOL)).all(-1)  # (S, M, T)
    first = inside.double().argmax(-1)
    for m in range(4):
        assert bool(inside[0, m, int(first[0, m]):].all())


# --------------------------------------------------------------------------------------------
# random samples


def _sensor_batch():
    """Three setups (teams 2, 3, 1; M = 4), N = 3 sensors, one agent without a sensor."""
    sensors = torch.zeros(3, 4, 3, dtype=torch.bool)
    sensors[0, 0, [0, 2]] = True
    sensors[0, 1, 1] = True
    sensors[1, 0, :] = True
    sensors[1, 2, 0] = True  # agent 1 of setup 1 carries nothing
    sensors[2, 0, 1] = True
    sensors[:, 3] = True  # padding carries everything: it must never measure
    mask = torch.tensor([[True, True, False, False], [True, True, True, False],
                         [True, False, False, False]])
    return sensors, mask


@pytest.mark.parametrize("exclusive", [True, False])
def test_random_samples_count_onboard_and_exclusive(exclusive):
    sensors, mask = _sensor_batch()
    T = 20
    n = torch.tensor([13, 40, 20])
    out = random_samples(sensors, mask, n, torch.tensor([1, 2, 3]), T=T, exclusive=exclusive)
    assert out.shape == (3, 4, T, 3) and out.dtype == torch.bool
    assert torch.equal(out.sum((1, 2, 3)), n)
    assert not bool((out & ~(sensors & mask[..., None])[:, :, None]).any())
    if exclusive:
        assert int(out.sum(-1).max()) <= 1


@pytest.mark.parametrize("exclusive", [True, False])
def test_random_samples_are_padding_batch_and_budget_invariant(exclusive):
    sensors, mask = _sensor_batch()
    T, seeds = 15, torch.tensor([5, 6, 7])
    n = torch.tensor([10, 12, 9])
    out = random_samples(sensors, mask, n, seeds, T=T, exclusive=exclusive)
    for s, size in enumerate([2, 3, 1]):
        alone = random_samples(sensors[s:s + 1, :size], mask[s:s + 1, :size], n[s:s + 1],
                               seeds[s:s + 1], T=T, exclusive=exclusive)
        assert torch.equal(alone[0], out[s, :size])
    more = random_samples(sensors, mask, n + 5, seeds, T=T, exclusive=exclusive)
    assert bool((more | ~out).all())  # a larger budget keeps the smaller one's samples
    other = random_samples(sensors, mask, n, seeds + 100, T=T, exclusive=exclusive)
    assert not torch.equal(other, out)


@pytest.mark.parametrize("exclusive", [True, False])
def test_random_samples_are_uniform(exclusive):
    # agent 0 carries sensors {0, 2}, agent 1 sensor {1}; T = 4; many seeds at once
    R, T, n = 3000, 4, 3
    sensors = torch.zeros(R, 3, 3, dtype=torch.bool)
    sensors[:, 0, [0, 2]] = True
    sensors[:, 1, 1] = True
    sensors[:, 2] = True
    mask = torch.tensor([True, True, False]).expand(R, 3)
    out = random_samples(sensors, mask, torch.full((R,), n), torch.arange(R), T=T,
                         exclusive=exclusive).numpy()
    onboard = (sensors & mask[..., None])[0].numpy()
    counts = out.sum(0).transpose(1, 0, 2)[:, onboard]  # (T, triples)
    if exclusive:  # a slot with probability n / 8, then its agent's sensors equally
        share = np.array([0.5, 0.5, 1.0])[None].repeat(T, 0)  # triples: (0, 0), (0, 2), (1, 1)
        expected = R * n / (2 * T) * share
    else:
        expected = np.full(counts.shape, R * n / onboard.sum() / T)
    stat = float(((counts - expected) ** 2 / expected).sum())
    assert stat < chi2.ppf(1 - 1e-6, counts.size - 1)
    # the joint draw: every set of n slots (or triples) equally likely
    slots = out[:, :2].any(-1) if exclusive else out.transpose(0, 2, 1, 3)[:, :, onboard]
    chosen = slots.reshape(R, -1)
    _, freq = np.unique(chosen, axis=0, return_counts=True)
    combos = math.comb(chosen.shape[1], n)
    assert freq.size == combos
    stat = float(((freq - R / combos) ** 2 / (R / combos)).sum())
    assert stat < chi2.ppf(1 - 1e-6, combos - 1)


def test_random_samples_capacity_and_bad_input():
    sensors, mask = _sensor_batch()
    seeds = torch.tensor([1, 2, 3])
    # exclusive capacity: T slots per real agent with a sensor: 2 T, 2 T (agent 1 has none), T
    T = 5
    out = random_samples(sensors, mask, torch.tensor([10, 10, 5]), seeds, T=T)
    assert int(out.sum()) == 25
    with pytest.raises(ValueError, match=r"n_samples\[1\] = 11 exceeds"):
        random_samples(sensors, mask, torch.tensor([10, 11, 5]), seeds, T=T)
    # non-exclusive: the onboard triples, 3 T, 4 T, T
    random_samples(sensors, mask, torch.tensor([15, 20, 5]), seeds, T=T, exclusive=False)
    with pytest.raises(ValueError, match=r"n_samples\[2\] = 6 exceeds"):
        random_samples(sensors, mask, torch.tensor([15, 20, 6]), seeds, T=T, exclusive=False)
    assert not bool(random_samples(sensors, mask, torch.zeros(3, dtype=torch.long), seeds,
                                   T=T).any())
    with pytest.raises(ValueError, match="n_samples must be non-negative"):
        random_samples(sensors, mask, torch.tensor([-1, 0, 0]), seeds, T=T)
    with pytest.raises(ValueError, match="seeds must have shape"):
        random_samples(sensors, mask, torch.tensor([1, 1, 1]), seeds[:2], T=T)
    with pytest.raises(ValueError, match="agent_mask must have shape"):
        random_samples(sensors, mask[:, :3], torch.tensor([1, 1, 1]), seeds, T=T)


def test_paths_reject_bad_input():
    starts, mask = _batch([2], M=2)
    kw = {"T": 10, "dt": 0.1, "u_max": 0.5}
    with pytest.raises(ValueError, match="T"):
        lawnmower_paths(starts, mask, **{**kw, "T": 0})
    with pytest.raises(ValueError, match="dt"):
        lawnmower_paths(starts, mask, **{**kw, "dt": -1.0})
    with pytest.raises(ValueError, match="u_max"):
        random_waypoint_paths(starts, mask, [0], **{**kw, "u_max": float("inf")})
    with pytest.raises(ValueError, match="lengths"):
        lawnmower_paths(starts, mask, **kw, lengths=(1.0,))
    with pytest.raises(ValueError, match="max_lanes"):
        lawnmower_paths(starts, mask, **kw, max_lanes=0)
    with pytest.raises(ValueError, match="margin"):
        random_waypoint_paths(starts, mask, [0], **kw, margin=0.5)
    with pytest.raises(ValueError, match="seeds must be non-negative"):
        random_waypoint_paths(starts, mask, [-3], **kw)
    outside = starts.clone()
    outside[0, 1] = torch.tensor([1.5, 0.5])
    with pytest.raises(ValueError, match=r"starts\[0, 1\].*outside the domain"):
        lawnmower_paths(outside, mask, **kw)
    # a padded agent may start anywhere
    lawnmower_paths(outside, torch.tensor([[True, False]]), **kw)
