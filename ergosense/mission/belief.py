"""The planner's belief about each map: Gaussian-process regression with the prior map as mean
(SPEC 10), batched over (element, sensor) pairs, and the planning maps derived from it.

Per batch element ``b`` (an element's sensor ``i``): ``phi_b(x) = m_b(x) + g_b(x)``, ``m_b`` the
prior map (looked up at the cell containing ``x``), ``g_b ~ GP(0, s_f^2 k_SE(. / l))`` with
``s_f = closed_loop.kernel_sd * scale_b`` and ``l = closed_loop.length_scale``, observations with
noise std ``max(noise_i, noise_floor) * scale_b``. The ``exact`` route (default) is
:func:`ergosense.belief.exact_posterior` in float64 at every cell centre; ``reduced_rank`` is the
Hilbert-space GP (:func:`ergosense.belief.reduced_rank_posterior`, ``n_basis`` per axis, a
``margin`` of the domain against the mirror-wall artefact of a Neumann basis). The exact route
is the default: at the observation counts of a mission (tens to low hundreds per element) it is
no slower than a reduced-rank basis large enough to match it, which needs a margin
(``benchmarks/belief.py``; numbers in ``benchmarks/README.md``).

Hyperparameters: ``length_scale`` and ``kernel_sd`` are config values, or (``closed_loop.fit``,
the default) chosen every round by empirical Bayes: for every (element, sensor) pair, the pair of
the candidate grids that maximises the log marginal likelihood of its observations (each map
its own smoothness; an element's belief depends on its own samples only). Before the first
observation the configured values hold.

The planning map of a round is the posterior ``mean``, or ``ucb`` = mean + ``kappa`` sd (more
weight where the belief is uncertain), clipped below at ``floor`` times its maximum.
"""

from __future__ import annotations

import torch

from ..belief import exact_grid_posterior, log_marginal_likelihood, reduced_rank_posterior
from ..belief.exact import scaled_sq_dist
from ..belief.groups import compact, count_groups
from ..belief.reduced_rank import grid_centres
from .measurement import Observations, map_values
from .settings import MissionSettings


class MapBelief:
    """Posterior maps of ``prior`` ``(E, N, G1, G2)`` given observations (module docstring)."""

    def __init__(self, prior: torch.Tensor, scale: torch.Tensor, noise, settings: MissionSettings,
                 lengths):
        self.prior = prior.to(torch.float64)
        self.scale = scale.to(torch.float64)  # (E, N)
        self.settings = settings
        self.lengths = tuple(float(v) for v in lengths)
        rel = torch.as_tensor(noise, dtype=torch.float64).clamp_min(settings.noise_floor)
        self.noise_sd = rel[None, :] * self.scale  # (E, N)
        E, N, G1, G2 = prior.shape
        self.centres = grid_centres((G1, G2), self.lengths)
        self.length_scale = torch.full((E, N), settings.length_scale, dtype=torch.float64)
        self.kernel_sd = torch.full((E, N), settings.kernel_sd, dtype=torch.float64)

    def fit(self, obs: Observations, mean_train: torch.Tensor | None = None,
            elements: torch.Tensor | None = None) -> None:
        """Empirical Bayes over the candidate grids, per (element, sensor) (module docstring).

        Args:
            obs: observations of the batch elements ``elements`` ``(b,)`` (of ``B = E N``;
                ``None``: all of them); ``mean_train`` ``(b, n)``: the prior at them, if already
                looked up. Elements without observations keep their values.
        """
        E, N = self.scale.shape
        index = torch.arange(E * N) if elements is None else elements
        if mean_train is None:
            prior = self.prior.reshape(E * N, *self.prior.shape[-2:])[index]
            mean_train = map_values(prior, obs.x, self.lengths)
        sn2 = self.noise_sd.reshape(-1)[index] ** 2
        scale = self.scale.reshape(-1)[index]
        best = torch.full(index.shape, -torch.inf, dtype=torch.float64)
        ell_best = self.length_scale.reshape(-1)[index]
        ksd_best = self.kernel_sd.reshape(-1)[index]
        x = torch.where(obs.mask[..., None], obs.x, 0.0)
        sq = scaled_sq_dist(x, x)  # shared by every candidate
        for ell in self.settings.fit_length_scales:
            correlation = torch.exp(-sq / (2.0 * ell * ell))
            for ksd in self.settings.fit_kernel_sds:
                lml = log_marginal_likelihood(
                    obs.x, obs.y, obs.mask, length_scale=ell, signal_var=(ksd * scale) ** 2,
                    noise_var=sn2, mean_train=mean_train, correlation=correlation)
                better = lml > best
                best = torch.where(better, lml, best)
                ell_best = torch.where(better, ell, ell_best)
                ksd_best = torch.where(better, ksd, ksd_best)
        seen = obs.mask.any(dim=1)
        self.length_scale.view(-1)[index[seen]] = ell_best[seen]
        self.kernel_sd.view(-1)[index[seen]] = ksd_best[seen]

    def posterior(self, obs: Observations) -> tuple[torch.Tensor, torch.Tensor]:
        """``(mean, sd)``, each ``(E, N, G1, G2)`` float64, given ``obs`` (``B = E N``); fits the
        hyperparameters first when ``closed_loop.fit``. The exact route runs by groups of
        similar observation counts (:mod:`ergosense.belief.groups`)."""
        E, N, G1, G2 = self.prior.shape
        B = E * N
        prior = self.prior.reshape(B, G1, G2)
        if self.settings.belief != "exact":
            sf2 = (self.kernel_sd * self.scale).reshape(B) ** 2
            post = reduced_rank_posterior(
                prior, obs.x, obs.y, obs.mask, n_basis=self.settings.n_basis,
                length_scale=self.settings.length_scale, signal_var=sf2,
                noise_var=self.noise_sd.reshape(B) ** 2, lengths=self.lengths,
                margin=self.settings.margin)
            mean, sd = post.predict_grid(sd=True)
            return mean.reshape(E, N, G1, G2), sd.reshape(E, N, G1, G2)
        mask, x, y = compact(obs.mask, obs.x, obs.y)
        mean = prior.clone()
        var = ((self.kernel_sd * self.scale).reshape(B) ** 2)[:, None, None].expand(
            B, G1, G2).clone()
        for index, n in count_groups(mask):
            group = Observations(x[index, :n], y[index, :n], mask[index, :n])
            mean_train = map_values(prior[index], group.x, self.lengths)
            if self.settings.fit:
                self.fit(group, mean_train, index)
            mean[index], var[index] = exact_grid_posterior(
                group.x, group.y, group.mask, self.centres,
                length_scale=self.length_scale.reshape(B)[index],
                signal_var=(self.kernel_sd * self.scale).reshape(B)[index] ** 2,
                noise_var=self.noise_sd.reshape(B)[index] ** 2, mean_train=mean_train,
                prior_map=prior[index])
        return mean.reshape(E, N, G1, G2), var.sqrt().reshape(E, N, G1, G2)

    def planning_maps(self, mean: torch.Tensor, sd: torch.Tensor) -> torch.Tensor:
        """The maps a round plans on, ``(E, N, G1, G2)`` (module docstring)."""
        m = mean + self.settings.kappa * sd if self.settings.map == "ucb" else mean
        top = m.amax(dim=(-2, -1), keepdim=True).clamp_min(1e-12)
        return torch.maximum(m, self.settings.floor * top)

    def errors(self, mean: torch.Tensor, sd: torch.Tensor, truth: torch.Tensor):
        """Belief RMSE against the true maps and mean posterior sd on the grid, both relative to
        the scale: ``(E, N)`` each."""
        rmse = ((mean - truth.to(torch.float64)) ** 2).mean(dim=(-2, -1)).sqrt()
        return rmse / self.scale, sd.mean(dim=(-2, -1)) / self.scale
