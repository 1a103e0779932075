"""The closed-loop report's statistics: Holm's correction, the gap closed, the controls' checks
(experiments/closed_loop_report.py on a small synthetic table)."""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import closed_loop_report as report  # noqa: E402
from _compare import holm, holm_significance, wilcoxon  # noqa: E402


def test_holm_equals_its_step_down_definition():
    g = np.random.default_rng(0)
    for m in (1, 2, 5, 9):
        p = g.uniform(0, 0.2, m)
        adjusted = holm(p)
        order = np.argsort(p)
        for rank, i in enumerate(order):
            ref = max(min(1.0, (m - j) * p[order[j]]) for j in range(rank + 1))
            assert adjusted[i] == pytest.approx(ref)
        # rejections at alpha: the step-down rule, stopping at the first acceptance
        reject = np.zeros(m, bool)
        for rank, i in enumerate(order):
            if p[i] >= 0.05 / (m - rank):
                break
            reject[i] = True
        np.testing.assert_array_equal(adjusted < 0.05, reject)
    comp = pd.DataFrame({"p_value": [0.001, 0.03, 0.04], "rel_change": [-0.1, 0.2, -0.3]})
    assert holm_significance(comp) == (1, 0)  # Holm: 0.003, 0.06, 0.06


def _table():
    """Final rows of 8 setups: offline 1.0, closed loop 0.8, replan_prior 0.9, oracle 0.7,
    offline on the truth 0.6 (+ setup noise), one method, two cells."""
    g = np.random.default_rng(1)
    level = {"offline": 1.0, "closed_loop": 0.8, "replan_prior": 0.9, "oracle": 0.6,
             "offline_truth": 0.6}
    rows = []
    for (scenario, mode, setup, obj) in itertools.product(("single", "homogeneous"), level,
                                                          range(8), range(2)):
        rows.append({"dataset": "synthetic", "scenario": scenario, "method": "m", "mode": mode,
                     "prior_noise": 0.5, "budget": 0.5, "setup": setup, "objective": obj,
                     "metric": level[mode] * (1 + 0.01 * setup) + 0.001 * g.standard_normal(),
                     "final": True})
    return pd.DataFrame(rows)


def test_gap_closed_and_the_comparisons():
    s = report.summary(_table())
    gaps = s["gaps"]
    # (1.0 - 0.8) / (1.0 - 0.6) = 0.5, up to the small noise
    np.testing.assert_allclose(gaps["closed"], 0.5, atol=0.02)
    c = s["closed_vs_offline"]
    assert len(c) == 2 and (c.rel_change < 0).all() and holm_significance(c) == (2, 0)
    v = s["closed_vs_replan_prior"]
    assert holm_significance(v) == (2, 0)
    _, cost = s["replanning_cost"]
    np.testing.assert_allclose(cost["median_excess"], 0.0, atol=0.01)


def test_gap_intervals_resample_the_setups_of_every_cell_alike():
    sm = report.setup_means(_table())
    got = report.gap_intervals(sm, "m", reps=200, seed=3)
    # a plain loop over the same draws: each replicate's setups, each cell's gap, the median
    for scenario, (low, high) in got.items():
        g = sm[sm.scenario == scenario]
        setups = np.sort(g.setup.unique())
        draws = np.random.default_rng(3).integers(0, len(setups), size=(200, len(setups)))
        medians = []
        for d in draws:
            rows = [g[g.setup == setups[i]] for i in d]
            means = pd.concat(rows).groupby([*report.CELL, "mode"])["metric"].mean().unstack()
            gap = means["offline"] - means["offline_truth"]
            medians.append(((means["offline"] - means["closed_loop"]) / gap).median())
        assert (low, high) == pytest.approx(tuple(np.percentile(medians, [2.5, 97.5])),
                                            rel=1e-12)
        assert low <= 0.5 <= high and high - low < 0.05  # every setup closes ~half the gap
    # setups that disagree widen it: half close the whole gap, half none
    t = _table()
    closed = t["mode"] == "closed_loop"
    t.loc[closed, "metric"] = np.where(t.loc[closed, "setup"] < 4, 0.6, 1.0)
    wide = report.gap_intervals(report.setup_means(t), "m", reps=200, seed=3)
    assert all(hi - lo > 0.3 for lo, hi in wide.values())


def test_belief_rises_are_listed_with_their_paired_test():
    g = np.random.default_rng(2)
    rows = []
    for budget, setup, rnd, obj in itertools.product((0.25, 0.5), range(12), range(3), range(2)):
        level = {0: 0.10, 1: 0.08, 2: 0.07}[rnd]
        if budget == 0.5 and rnd == 2:
            level = 0.09  # every setup's belief rises in the last round
        noise = 0.004 * g.standard_normal() if budget == 0.25 else 0.0001 * setup
        rows.append({"dataset": "synthetic", "scenario": "single", "method": "m",
                     "mode": "closed_loop", "prior_noise": 0.5, "budget": budget,
                     "setup": setup, "objective": obj, "round": rnd,
                     "belief_rmse": level + noise})
    df = pd.DataFrame(rows)
    rises = report.belief_rises(df, "m")
    # the real rise is listed and significant after Holm; no falling round is listed
    real = rises[rises.budget == 0.5]
    assert list(real["round"]) == [3] and real.p_holm.iloc[0] < 0.05
    assert len(rises) == 1 and (rises.after > rises.before).all()
    assert "round 3" in report.belief_rise_lines(df)
    # Holm over all 4 round-to-round comparisons: adjusted p >= raw p
    assert (rises.p_holm >= rises.p_value).all()


def _family(n_cells=4, setups=16, effect=-0.1, seed=3):
    g = np.random.default_rng(seed)
    out = []
    for _ in range(n_cells):
        b = 1 + 0.1 * g.standard_normal(setups)
        out.append((b * (1 + effect) + 0.02 * g.standard_normal(setups), b))
    return out


def test_the_count_bootstrap_equals_one_test_per_draw():
    pairs = _family(effect=-0.02)  # a small effect: counts vary from draw to draw
    got = report.count_bootstrap(pairs, reps=40, seed=5)
    draws = np.random.default_rng(5).integers(0, 16, size=(40, 16))
    ref = np.array([holm_significance(pd.DataFrame(
        {"p_value": [wilcoxon(a[d], b[d]) for a, b in pairs],
         "rel_change": [a[d].mean() / b[d].mean() - 1 for a, b in pairs]})) for d in draws])
    np.testing.assert_array_equal(got[:, :2], ref)
    # the third column: significantly worse by the signed-rank sums' sign
    p = np.array([[wilcoxon(a[d], b[d]) for a, b in pairs] for d in draws])
    w = np.array([[_rank_sum_reference(a[d] - b[d]) for a, b in pairs] for d in draws])
    significant = np.array([report.holm(row) for row in p]) < 0.05
    np.testing.assert_array_equal(got[:, 2], (significant & (w > 0)).sum(1))
    assert len(set(map(tuple, got))) > 1
    twice = report.count_bootstrap(pairs, size=32, reps=40, seed=5)
    assert twice[:, 0].mean() >= got[:, 0].mean()  # more setups, more power


def _rank_sum_reference(d) -> float:
    """W+ - W- by its definition: rank the non-zero |d| (ties averaged), sum the signed ranks."""
    d = np.asarray(d, dtype=float)
    nz = d[d != 0]
    ranks = np.empty(len(nz))
    order = np.argsort(np.abs(nz), kind="stable")
    sorted_abs = np.abs(nz)[order]
    i = 0
    while i < len(nz):
        j = i
        while j + 1 < len(nz) and sorted_abs[j + 1] == sorted_abs[i]:
            j += 1
        ranks[order[i:j + 1]] = (i + j) / 2 + 1
        i = j + 1
    return float((np.sign(nz) * ranks).sum())


def test_signed_rank_sums_and_the_direction_check():
    d = np.array([[0.5, -0.1, 0.0, 0.5, -2.0], [1.0, 2.0, 3.0, 0.0, 0.0]])
    np.testing.assert_allclose(report.signed_rank_sum(d),
                               [_rank_sum_reference(row) for row in d])
    # the means say worse (one large loss), the ranks say better (most setups gain)
    a = np.array([0.9] * 20 + [5.0])
    b = np.ones(21)
    assert np.mean(a) > np.mean(b) and report.signed_rank_sum((a - b)[None])[0] < 0
    assert "disagree in 1 of mixed" in report.direction_line({"mixed": [(a, b)]})
    assert "agree in every one" in report.direction_line({"clear": [(b * 0.5, b)]})


def test_the_count_bootstrap_of_a_clear_effect_and_of_none():
    clear = report.count_bootstrap(_family(effect=-0.3), reps=30)
    assert (clear[:, 0] == 4).all() and (clear[:, 1] == 0).all()
    same = [(b.copy(), b) for _, b in _family()]  # no difference at all: never significant
    assert (report.count_bootstrap(same, reps=10) == 0).all()
    line = report.power_line(_family(effect=-0.3), target=3)
    assert "at least 3 in 100%" in line and "with 32 setups a comparison" in line
    assert report.power_line(_family(setups=13), target=3) is None  # too few for the bootstrap
    with pytest.raises(ValueError, match="same setups"):
        report.count_bootstrap([(np.ones(3), np.ones(3)), (np.ones(4), np.ones(4))])


def test_wilcoxon_rows_equal_one_test_per_row():
    from _compare import wilcoxon, wilcoxon_rows

    g = np.random.default_rng(0)
    for n in (1, 2, 5, 14, 25, 51):
        a = np.round(g.normal(0, 1, (12, n)), 1)  # ties and zeros
        b = np.round(g.normal(0.3, 1, (12, n)), 1)
        a[:2] = b[:2]  # no difference at all
        a[2:5] = b[2:5] + g.normal(0, 1, (3, n))  # no ties
        ref = np.array([wilcoxon(x, y) for x, y in zip(a, b, strict=True)])
        np.testing.assert_array_equal(wilcoxon_rows(a, b), ref)
