"""Tests for the cosine Fourier basis, trajectory statistics and the ergodic metric (SPEC 1-2).

Every reference below is written independently from the SPEC's formulas with plain Python loops
(``math.cos``), never with ergosense's own vectorised helpers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import ergosense
from ergosense import Domain, make_problem, score_trajectory
from ergosense.core.basis import FourierBasis, metric_weights
from ergosense.core.metric import ergodic_metric
from ergosense.core.objective import ObjectiveSettings, mosse_objective, plain_objective
from ergosense.core.sensing import relaxed_decisions

# ---------------------------------------------------------------------------------------------
# Independent references (SPEC 1-2), plain loops
# ---------------------------------------------------------------------------------------------


def ref_h(k1, k2, L1, L2):
    """``h_k = sqrt(prod_d L_d * (1 if k_d == 0 else 1/2))``."""
    f1 = L1 * (1.0 if k1 == 0 else 0.5)
    f2 = L2 * (1.0 if k2 == 0 else 0.5)
    return math.sqrt(f1 * f2)


def ref_F(k1, k2, x1, x2, L1, L2):
    """``F_k(x) = prod_d cos(k_d pi x_d / L_d) / h_k``."""
    return (
        math.cos(k1 * math.pi * x1 / L1) * math.cos(k2 * math.pi * x2 / L2) / ref_h(k1, k2, L1, L2)
    )


def ref_lambda(K):
    return [[(1.0 + k1 * k1 + k2 * k2) ** -1.5 for k2 in range(K)] for k1 in range(K)]


def ref_map_coefficients(phi, K, L1, L2):
    """``xi_k = sum_cells density(x) F_k(x) cell_area`` with the ij cell-centre convention."""
    G1, G2 = len(phi), len(phi[0])
    area = L1 * L2 / (G1 * G2)
    total = 0.0
    for i in range(G1):
        for j in range(G2):
            total += float(phi[i][j])
    xi = [[0.0] * K for _ in range(K)]
    for k1 in range(K):
        for k2 in range(K):
            acc = 0.0
            for i in range(G1):
                for j in range(G2):
                    x1 = (i + 0.5) * L1 / G1
                    x2 = (j + 0.5) * L2 / G2
                    acc += float(phi[i][j]) / (total * area) * ref_F(k1, k2, x1, x2, L1, L2) * area
            xi[k1][k2] = acc
    return xi


def ref_traj_coefficients(points, weights, K, L1, L2):
    """``c_k(w) = sum_p w_p F_k(x_p) / sum_p w_p`` (0 if all weights vanish)."""
    wsum = 0.0
    for w in weights:
        wsum += float(w)
    c = [[0.0] * K for _ in range(K)]
    if wsum == 0.0:
        return c
    for k1 in range(K):
        for k2 in range(K):
            acc = 0.0
            for (x1, x2), w in zip(points, weights, strict=True):
                acc += float(w) * ref_F(k1, k2, float(x1), float(x2), L1, L2)
            c[k1][k2] = acc / wsum
    return c


def ref_metric(c, xi, K):
    lam = ref_lambda(K)
    acc = 0.0
    for k1 in range(K):
        for k2 in range(K):
            acc += lam[k1][k2] * (c[k1][k2] - xi[k1][k2]) ** 2
    return acc


def rel_err(a, b):
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def gaussian_map(G1, G2, L1, L2, centre, width):
    x1 = (np.arange(G1) + 0.5) * L1 / G1
    x2 = (np.arange(G2) + 0.5) * L2 / G2
    X1, X2 = np.meshgrid(x1, x2, indexing="ij")
    return np.exp(-((X1 - centre[0]) ** 2 + (X2 - centre[1]) ** 2) / (2 * width**2))


# ---------------------------------------------------------------------------------------------
# Basis and map coefficients
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("lengths", [(1.0, 1.0), (2.0, 0.5), (1.5, 1.0)])
def test_uniform_map_has_only_the_constant_coefficient(lengths):
    L1, L2 = lengths
    basis = FourierBasis(6, Domain(L1, L2))
    xi = basis.map_coefficients(np.full((12, 8), 3.7))
    expected0 = 1.0 / math.sqrt(L1 * L2)
    assert xi.shape == (6, 6)
    assert xi[0, 0] == pytest.approx(expected0, rel=1e-13)
    rest = xi.copy()
    rest[0, 0] = 0.0
    assert np.max(np.abs(rest)) < 1e-13


def test_lambda_weights():
    K = 7
    lam = FourierBasis(K).metric_weights(dtype=torch.float64).numpy()
    assert lam.shape == (K, K)
    np.testing.assert_allclose(lam, np.array(ref_lambda(K)), rtol=1e-15)
    np.testing.assert_allclose(metric_weights(K), np.array(ref_lambda(K)), rtol=1e-15)
    assert lam[0, 0] == 1.0
    assert lam[1, 0] == pytest.approx(2.0**-1.5)
    assert lam[2, 3] == pytest.approx(14.0**-1.5)


def test_basis_is_orthonormal_on_a_fine_grid():
    """Midpoint-rule Gram matrix of F_k on a fine grid is close to the identity."""
    L1, L2, K, G = 1.5, 0.7, 4, 400
    x1 = (np.arange(G) + 0.5) * L1 / G
    x2 = (np.arange(G) + 0.5) * L2 / G
    X1, X2 = np.meshgrid(x1, x2, indexing="ij")
    funcs = []
    for k1 in range(K):
        for k2 in range(K):
            h = ref_h(k1, k2, L1, L2)
            funcs.append((np.cos(k1 * np.pi * X1 / L1) * np.cos(k2 * np.pi * X2 / L2) / h).ravel())
    F = np.stack(funcs)
    gram = F @ F.T * (L1 * L2 / G**2)
    np.testing.assert_allclose(gram, np.eye(K * K), atol=1e-4)
    # the library's trajectory coefficients of the grid points with density weights 1/area
    # equal the same Gram row of F_0: c_k(1) = mean of F_k, F_0 = 1/sqrt(L1 L2)
    basis = FourierBasis(K, Domain(L1, L2))
    pos = torch.as_tensor(np.stack([X1.ravel(), X2.ravel()], -1)).reshape(1, 1, -1, 2)
    c = basis.trajectory_coefficients(pos, torch.ones(1, 1, G * G, 1, dtype=torch.float64))
    expected = np.zeros((K, K))
    expected[0, 0] = 1.0 / math.sqrt(L1 * L2)
    np.testing.assert_allclose(c[0, 0].numpy(), expected, atol=1e-4)


def test_map_coefficients_match_brute_force():
    rng = np.random.default_rng(3)
    L1, L2, K = 1.7, 0.9, 4
    phi = rng.uniform(0.0, 2.0, size=(7, 5))
    phi[2, 3] = 0.0
    xi = FourierBasis(K, Domain(L1, L2)).map_coefficients(phi)
    ref = ref_map_coefficients(phi.tolist(), K, L1, L2)
    assert rel_err(xi, ref) < 1e-12


def test_map_coefficients_batched_and_scale_invariant():
    rng = np.random.default_rng(4)
    basis = FourierBasis(5, Domain(1.2, 0.8))
    maps = rng.uniform(0.1, 1.0, size=(2, 3, 6, 9))
    xi = basis.map_coefficients(maps)
    assert xi.shape == (2, 3, 5, 5)
    for s in range(2):
        for n in range(3):
            np.testing.assert_allclose(
                xi[s, n], basis.map_coefficients(maps[s, n]), rtol=1e-12, atol=1e-15
            )
    # maps are normalised to densities: scaling changes nothing
    np.testing.assert_allclose(basis.map_coefficients(maps * 17.0), xi, rtol=1e-12, atol=1e-15)


def test_off_centre_peak_lands_where_placed_no_axis_swap():
    L1, L2, K = 1.5, 1.0, 12
    G1, G2 = 60, 40
    phi = gaussian_map(G1, G2, L1, L2, centre=(0.7, 0.2), width=0.08)
    assert np.unravel_index(np.argmax(phi), phi.shape)[0] == int(0.7 / L1 * G1)  # sanity
    xi = FourierBasis(K, Domain(L1, L2)).map_coefficients(phi)
    # reconstruct the density sum_k xi_k F_k(x) on a grid with the independent F_k
    g1 = (np.arange(150) + 0.5) * L1 / 150
    g2 = (np.arange(100) + 0.5) * L2 / 100
    X1, X2 = np.meshgrid(g1, g2, indexing="ij")
    rec = np.zeros_like(X1)
    for k1 in range(K):
        for k2 in range(K):
            h = ref_h(k1, k2, L1, L2)
            rec += xi[k1, k2] * np.cos(k1 * np.pi * X1 / L1) * np.cos(k2 * np.pi * X2 / L2) / h
    i, j = np.unravel_index(np.argmax(rec), rec.shape)
    peak = np.array([X1[i, j], X2[i, j]])
    assert np.linalg.norm(peak - np.array([0.7, 0.2])) < 0.06, peak
    # the swapped location is far from the argmax and much lower
    assert np.linalg.norm(peak - np.array([0.2, 0.7])) > 0.5
    i_sw, j_sw = int(0.2 / L1 * 150), int(0.7 / L2 * 100)
    assert rec[i_sw, j_sw] < 0.1 * rec[i, j]


def test_off_centre_peak_score_prefers_points_at_the_peak():
    """Points clustered at the placed peak score better than points at the swapped location."""
    L1, L2 = 1.5, 1.0
    phi = gaussian_map(60, 40, L1, L2, centre=(0.7, 0.2), width=0.08)
    rng = np.random.default_rng(0)
    near = np.array([0.7, 0.2]) + 0.08 * rng.standard_normal((400, 2))
    swapped = np.array([0.2, 0.7]) + 0.08 * rng.standard_normal((400, 2))
    good = score_trajectory(near, phi, domain=(L1, L2), K=8)
    bad = score_trajectory(swapped, phi, domain=(L1, L2), K=8)
    assert good < 0.2 * bad


# ---------------------------------------------------------------------------------------------
# Trajectory coefficients
# ---------------------------------------------------------------------------------------------


def test_trajectory_coefficients_match_brute_force():
    rng = np.random.default_rng(5)
    L1, L2, K = 1.3, 0.6, 4
    S, M, T, C = 2, 3, 5, 3
    pos = rng.uniform(0, 1, size=(S, M, T, 2)) * np.array([L1, L2])
    w = rng.uniform(0, 1, size=(S, M, T, C))
    w[..., 1] = 0.0  # a zero-weight channel
    w[1, :, :, 2] = 0.0
    w[0, 1, 2, 0] = 0.0
    basis = FourierBasis(K, Domain(L1, L2))
    c = basis.trajectory_coefficients(torch.as_tensor(pos), torch.as_tensor(w)).numpy()
    assert c.shape == (S, C, K, K)
    for s in range(S):
        for ch in range(C):
            points = pos[s].reshape(-1, 2).tolist()
            weights = w[s, :, :, ch].reshape(-1).tolist()
            ref = ref_traj_coefficients(points, weights, K, L1, L2)
            if sum(weights) == 0:
                assert np.all(c[s, ch] == 0.0)
            else:
                assert rel_err(c[s, ch], ref) < 1e-12
    assert np.all(c[:, 1] == 0.0)
    assert np.all(np.isfinite(c))


def test_trajectory_coefficients_weight_scale_and_shape_check():
    basis = FourierBasis(3)
    rng = np.random.default_rng(6)
    pos = torch.as_tensor(rng.uniform(size=(1, 2, 4, 2)))
    w = torch.as_tensor(rng.uniform(size=(1, 2, 4, 1)))
    np.testing.assert_allclose(
        basis.trajectory_coefficients(pos, 5.0 * w).numpy(),
        basis.trajectory_coefficients(pos, w).numpy(), rtol=1e-13,
    )
    with pytest.raises(ValueError, match="weights must have shape"):
        basis.trajectory_coefficients(pos, torch.ones(1, 2, 3, 1, dtype=torch.float64))


# ---------------------------------------------------------------------------------------------
# The ergodic metric and score_trajectory
# ---------------------------------------------------------------------------------------------


def _sample_from_map(phi, L1, L2, count, rng):
    G1, G2 = phi.shape
    p = (phi / phi.sum()).ravel()
    cells = rng.choice(G1 * G2, size=count, p=p)
    i, j = np.unravel_index(cells, (G1, G2))
    x1 = (i + rng.uniform(size=count)) * L1 / G1
    x2 = (j + rng.uniform(size=count)) * L2 / G2
    return np.stack([x1, x2], -1)


def test_metric_of_samples_from_the_map_tends_to_zero():
    L1, L2, K = 1.2, 1.0, 6
    phi = gaussian_map(48, 40, L1, L2, (0.4, 0.6), 0.2) + 0.5 * gaussian_map(
        48, 40, L1, L2, (0.9, 0.25), 0.1
    )
    rng = np.random.default_rng(7)
    scores = [
        score_trajectory(_sample_from_map(phi, L1, L2, n, rng), phi, domain=(L1, L2), K=K)
        for n in (200, 20_000, 200_000)
    ]
    assert scores[0] > scores[1] > scores[2]
    assert scores[2] < 2e-4
    # a trajectory parked at one point is far worse
    assert score_trajectory(np.full((100, 2), 0.05), phi, domain=(L1, L2), K=K) > 100 * scores[2]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_metric_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    L1, L2 = rng.uniform(0.5, 2.0, size=2)
    K = int(rng.integers(2, 6))
    phi = rng.uniform(0, 1, size=(6, 7))
    pts = rng.uniform(size=(15, 2)) * np.array([L1, L2])
    w = rng.uniform(size=15)
    xi_ref = ref_map_coefficients(phi.tolist(), K, L1, L2)
    c_ref = ref_traj_coefficients(pts.tolist(), w.tolist(), K, L1, L2)
    expected = ref_metric(c_ref, xi_ref, K)
    got = score_trajectory(pts, phi, domain=(L1, L2), K=K, weights=w)
    assert abs(got - expected) <= 1e-10 * max(abs(expected), 1.0)
    assert got == pytest.approx(expected, rel=1e-10)
    # ergodic_metric directly, batched over leading axes
    c = torch.as_tensor(np.array([c_ref, xi_ref]))
    xi = torch.as_tensor(np.array(xi_ref))
    lam = FourierBasis(K).metric_weights()
    phi_t = ergodic_metric(c, xi, lam)
    assert phi_t.shape == (2,)
    assert float(phi_t[0]) == pytest.approx(expected, rel=1e-10)
    assert float(phi_t[1]) == 0.0


def test_score_trajectory_weights():
    rng = np.random.default_rng(11)
    phi = rng.uniform(0.1, 1, size=(5, 5))
    pts = rng.uniform(size=(10, 2))
    K = 4
    xi = ref_map_coefficients(phi.tolist(), K, 1.0, 1.0)
    # unit weights: the plain statistic
    plain = ref_metric(ref_traj_coefficients(pts.tolist(), [1.0] * 10, K, 1.0, 1.0), xi, K)
    assert score_trajectory(pts, phi, K=K) == pytest.approx(plain, rel=1e-10)
    assert score_trajectory(pts, phi, K=K, weights=np.ones(10)) == pytest.approx(plain, rel=1e-10)
    # integer weights equal repeated points
    reps = np.array([1, 0, 2, 3, 1, 0, 1, 1, 2, 1])
    repeated = np.repeat(pts, reps, axis=0)
    assert score_trajectory(pts, phi, K=K, weights=reps) == pytest.approx(
        score_trajectory(repeated, phi, K=K), rel=1e-10
    )
    # all weights zero: c = 0, metric sum_k Lambda_k xi_k^2
    zero = score_trajectory(pts, phi, K=K, weights=np.zeros(10))
    assert zero == pytest.approx(ref_metric([[0.0] * K for _ in range(K)], xi, K), rel=1e-10)
    # a Domain object works like a tuple
    assert score_trajectory(pts, phi, domain=Domain(1.0, 1.0), K=K) == pytest.approx(plain)


@pytest.mark.parametrize(
    "points, weights, match",
    [
        (np.zeros((4, 3)), None, r"points must have shape \(P, 2\)"),
        (np.zeros(4), None, r"points must have shape \(P, 2\)"),
        (np.zeros((0, 2)), None, r"P >= 1"),
        (np.array([[0.1, np.nan], [0.2, 0.3]]), None, "NaN"),
        (np.array([[0.1, np.inf], [0.2, 0.3]]), None, "NaN/inf"),
        (np.full((3, 2), 0.5), np.array([1.0, -1.0, 1.0]), "non-negative"),
        (np.full((3, 2), 0.5), np.array([1.0, np.nan, 1.0]), "finite"),
        (np.full((3, 2), 0.5), np.ones(4), r"weights must have shape \(3,\)"),
    ],
)
def test_score_trajectory_rejects_bad_input(points, weights, match):
    phi = np.ones((4, 4))
    with pytest.raises(ValueError, match=match):
        score_trajectory(points, phi, K=3, weights=weights)


@pytest.mark.parametrize(
    "phi, match",
    [
        (np.full((4, 4), np.nan), "NaN"),
        (-np.ones((4, 4)), "negative"),
        (np.zeros((4, 4)), "zero everywhere"),
        (np.ones(4), "grid"),
    ],
)
def test_score_trajectory_rejects_bad_maps(phi, match):
    with pytest.raises(ValueError, match=match):
        score_trajectory(np.full((3, 2), 0.5), phi, K=3)


def test_score_trajectory_is_exported():
    assert ergosense.score_trajectory is score_trajectory
    assert ergosense.ergodic_metric is ergodic_metric


# ---------------------------------------------------------------------------------------------
# Gradients (float64 gradcheck)
# ---------------------------------------------------------------------------------------------


def test_gradcheck_trajectory_coefficients():
    basis = FourierBasis(3, Domain(1.3, 0.8))
    gen = torch.Generator().manual_seed(0)
    pos = (torch.rand(2, 2, 4, 2, generator=gen, dtype=torch.float64)
           * torch.tensor([1.3, 0.8], dtype=torch.float64)).requires_grad_()
    w = (torch.rand(2, 2, 4, 2, generator=gen, dtype=torch.float64) + 0.1).requires_grad_()
    assert torch.autograd.gradcheck(basis.trajectory_coefficients, (pos, w), eps=1e-6, atol=1e-7)


def _tiny_problem(teams, **kw):
    rng = np.random.default_rng(1)
    maps = rng.uniform(0.1, 1.0, size=(teams[0].shape[1], 6, 5))
    return make_problem(
        maps, teams, 0.5, K=4, T=6, dt=0.1, u_max=0.5, domain=(1.2, 0.9),
        dtype=torch.float64, **kw,
    )


@pytest.mark.parametrize(
    "teams",
    [
        [np.array([[1, 1, 1]], dtype=bool)],  # one agent, all sensors
        [np.array([[1, 0], [1, 1]], dtype=bool)],  # two agents, heterogeneous
        [np.array([[1, 1]], dtype=bool), np.array([[1, 0], [0, 1]], dtype=bool)],  # padded batch
    ],
)
def test_gradcheck_mosse_objective(teams):
    problem = _tiny_problem(teams)
    S, M, N, T = problem.n_setups, problem.max_agents, problem.n_objectives, problem.T
    dyn = problem.dynamics
    weights = ObjectiveSettings(beta=0.1, budget_weight=1.0, boundary_weight=10.0,
                                control_weight=0.1)
    gen = torch.Generator().manual_seed(2)
    v = torch.randn(S, M, T - 1, 2, generator=gen, dtype=torch.float64).requires_grad_()
    z = torch.randn(S, M, T, N + 1, generator=gen, dtype=torch.float64).requires_grad_()

    def loss(v, z):
        x = dyn.rollout(problem.start_states, v, problem.dt)
        lam = relaxed_decisions(z, problem.sensor_mask, problem.agent_mask)
        out, _ = mosse_objective(problem, x, dyn.controls(v), lam, weights)
        return out.sum()

    assert torch.autograd.gradcheck(loss, (v, z), eps=1e-6, atol=1e-7)


def test_gradcheck_mosse_objective_outside_domain():
    """The boundary term is differentiable where agents leave the domain."""
    teams = [np.array([[1, 0], [1, 1]], dtype=bool)]
    problem = _tiny_problem(teams, starts=[np.array([[0.02, 0.5], [1.0, 0.88]])])
    S, M, N, T = problem.n_setups, problem.max_agents, problem.n_objectives, problem.T
    dyn = problem.dynamics
    weights = ObjectiveSettings(boundary_weight=10.0)
    v = torch.tensor([-3.0, 0.4]).repeat(S, M, T - 1, 1).double()
    v[:, 1] = torch.tensor([2.0, 1.5], dtype=torch.float64)
    v = (v + 0.1 * torch.randn(v.shape, generator=torch.Generator().manual_seed(3),
                              dtype=torch.float64)).requires_grad_()
    z = torch.zeros(S, M, T, N + 1, dtype=torch.float64, requires_grad=True)

    def loss(v, z):
        x = dyn.rollout(problem.start_states, v, problem.dt)
        lam = relaxed_decisions(z, problem.sensor_mask, problem.agent_mask)
        out, _ = mosse_objective(problem, x, dyn.controls(v), lam, weights)
        return out.sum()

    x = dyn.rollout(problem.start_states, v.detach(), problem.dt)
    assert float(x[..., 0].min()) < 0 and float(x[..., 1].max()) > 0.9  # really outside
    assert torch.autograd.gradcheck(loss, (v, z), eps=1e-6, atol=1e-7)


@pytest.mark.parametrize(
    "teams",
    [[np.array([[1, 1]], dtype=bool)], [np.array([[1], [1]], dtype=bool), np.array([[1]], bool)]],
)
def test_gradcheck_plain_objective(teams):
    problem = _tiny_problem(teams)
    S, M, T = problem.n_setups, problem.max_agents, problem.T
    dyn = problem.dynamics
    weights = ObjectiveSettings(boundary_weight=10.0, control_weight=0.2)
    v = torch.randn(S, M, T - 1, 2, generator=torch.Generator().manual_seed(4),
                    dtype=torch.float64).requires_grad_()

    def loss(v):
        x = dyn.rollout(problem.start_states, v, problem.dt)
        out, _ = plain_objective(problem, x, dyn.controls(v), weights)
        return out.sum()

    assert torch.autograd.gradcheck(loss, (v,), eps=1e-6, atol=1e-7)


def test_padded_agents_get_no_gradient():
    teams = [np.array([[1, 1]], dtype=bool), np.array([[1, 0], [0, 1], [1, 1]], dtype=bool)]
    problem = _tiny_problem(teams)
    S, M, N, T = problem.n_setups, problem.max_agents, problem.n_objectives, problem.T
    dyn = problem.dynamics
    v = torch.randn(S, M, T - 1, 2, generator=torch.Generator().manual_seed(5),
                    dtype=torch.float64).requires_grad_()
    z = torch.randn(S, M, T, N + 1, generator=torch.Generator().manual_seed(6),
                    dtype=torch.float64).requires_grad_()
    x = dyn.rollout(problem.start_states, v, problem.dt)
    lam = relaxed_decisions(z, problem.sensor_mask, problem.agent_mask)
    out, _ = mosse_objective(problem, x, dyn.controls(v), lam,
                             ObjectiveSettings(control_weight=0.5))
    out.sum().backward()
    assert torch.all(v.grad[0, 1:] == 0)
    assert torch.all(z.grad[0, 1:] == 0)
    assert torch.all(z.grad[1, 0, :, 1] == 0)  # sensor 1 not on agent 0 of setup 1
    assert torch.any(v.grad[0, 0] != 0)
    assert torch.all(torch.isfinite(v.grad)) and torch.all(torch.isfinite(z.grad))
