"""``uniform`` across mission rounds: the round robin continues from the executed past, so a
mission's per-sensor shares are the offline plan's."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import ergosense as es
from ergosense.experiment.setups import team_for
from ergosense.maps import perturb_maps, synthetic_maps
from ergosense.mission import MissionSettings, run_mission
from ergosense.sampling.baselines import rotation_counts, uniform_samples

S = 6
TRUTH = synthetic_maps(S, grid=16, seed=3)
PRIOR = perturb_maps(TRUTH, 0.5, 2.0, 0, np.arange(S))


def _teams(scenario):
    return [team_for(scenario, 1 if scenario == "single" else 2 + s % 4, 3, 0, s)
            for s in range(S)]


def _counts(scenario, budget, T, rounds):
    """Per-sensor sample counts ``(S, N)`` of a ``uniform`` mission of ``rounds`` rounds."""
    p = es.make_problem(PRIOR, _teams(scenario), [budget] * S, K=4, T=T, seeds=list(range(S)),
                        dtype=torch.float64)
    res = run_mission(p, TRUTH, PRIOR, "uniform", es.SolverSettings(iterations=3),
                      MissionSettings(enabled=True, rounds=rounds), seed=0,
                      setup_ids=np.arange(S), element_setup=np.arange(S))
    assert (res.samples.sum(dim=(1, 2, 3)) == p.n_samples).all()  # exactly n samples
    return res.samples.sum(dim=(1, 2)).numpy(), p


@pytest.mark.parametrize("scenario", ["single", "homogeneous", "heterogeneous"])
@pytest.mark.parametrize("budget,T", [(0.1, 40), (0.25, 20), (0.5, 40)])
def test_mission_shares_equal_the_offline_plans(scenario, budget, T):
    offline, p = _counts(scenario, budget, T, 1)
    mission, _ = _counts(scenario, budget, T, 4)
    assert np.abs(mission - offline).max() <= 1, (offline.tolist(), mission.tolist())
    if scenario != "heterogeneous":  # every agent carries every sensor: exactly the offline counts
        np.testing.assert_array_equal(mission, offline)
    masks = p.sensor_mask.numpy()
    for s in range(S):  # the offline plan is the round robin of rotation_counts
        m = int(p.team_sizes[s])
        np.testing.assert_array_equal(offline[s], rotation_counts(masks[s, :m],
                                                                  int(p.n_samples[s])))


def test_ten_samples_over_four_rounds_split_four_three_three():
    """The defect this fixes: restarting at sensor 0 every round gave 4/4/2, not 4/3/3."""
    mission, p = _counts("single", 0.25, 40, 4)
    assert (p.n_samples == 10).all()
    assert (mission == [4, 3, 3]).all()


def test_offline_rule_unchanged():
    """Without a past: agent ``a``'s ``j``-th measurement at ``floor((j + 1/2) T / n_a)`` with
    its ``(j mod k)``-th onboard sensor, ``n div M`` each, one more for the first ``n mod M``."""
    teams = _teams("heterogeneous")
    p = es.make_problem(PRIOR, teams, [0.3] * S, K=4, T=17, seeds=list(range(S)))
    M_max = p.agent_mask.shape[1]
    pos = torch.zeros(S, M_max, 17, 2)
    out = uniform_samples(p, pos).numpy()
    for s, team in enumerate(teams):
        M, n = team.shape[0], int(p.n_samples[s])
        expected = np.zeros((M_max, 17, 3), dtype=bool)
        for a in range(M):
            k = n // M + (a < n % M)
            onboard = np.flatnonzero(team[a])
            for j in range(k):
                expected[a, int(np.floor((j + 0.5) * 17 / k)), onboard[j % onboard.size]] = True
        np.testing.assert_array_equal(out[s], expected)
