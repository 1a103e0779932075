"""The planner's belief about each map: Gaussian-process regression with the prior map as mean
(SPEC 10), batched over (element, sensor) pairs, and the planning maps derived from it.

Per batch element ``b`` (an element's sensor ``i``, scale ``S_b`` the prior map's maximum),
``closed_loop.residual`` says which error of the prior the GP models:

* ``log`` (default): the prior is off by a smooth factor,
  ``log((phi_b(x) + c) / (m_b(x) + c)) = g_b(x)``, ``c = closed_loop.log_offset * S_b`` (keeps
  the logarithm finite where a map is 0). An observation ``y`` enters as
  ``log(t / (m_b(x) + c))``, ``t = max(y, 0) + c``, with the delta-method noise std
  ``s_n S_b / (m_b(x) + c)`` (``closed_loop.noise_weight=prior``; ``observation``:
  ``s_n S_b / t``, a weight correlated with the observation's own noise). The belief's map is
  the posterior median ``(m + c) exp(E[g]) - c`` (the mean ``exp(E[g] + Var[g] / 2)`` would
  inflate every unexplored cell by ``exp(s_f^2 / 2)``),
  its sd the log-normal's ``(m + c) exp(E[g] + Var[g] / 2) sqrt(exp(Var[g]) - 1)``.
* ``additive``: ``phi_b(x) = m_b(x) + S_b g_b(x)``, the noise std ``s_n S_b``.

``g_b ~ GP(0, s_f^2 k_SE(. / l))``, with ``m_b`` the prior map at the cell containing ``x``.

The trend (``closed_loop.trend``, default on): the residual also holds
``w(x) (alpha + delta h(x))`` with ``h`` the slope feature, the log prior ``log(m + c)``
(``additive``: ``m / S``) centred on its grid mean, and ``w = m / (m + c)`` (``additive``: 1),
so that the trend acts where the map is: a factor's error vanishes where the map does, and a
slope fitted where the samples are is not extrapolated into a map's empty regions. The
coefficients are Gaussian, ``alpha ~ N(mu_0, b_0)``, ``delta ~ N(mu_1, b_1)`` (``b =
trend_sd^2``, ``mu = trend_mean``: the GP and the coefficients' deviations then model
``r - H mu``, and ``G mu`` is added back on the grid), and marginalised in closed form
(:func:`ergosense.belief.exact.exact_grid_posterior` and
:func:`ergosense.belief.selection.evidence_grid`). The default ``mu = (0, -0.6)``, sds ``(0.5,
0.3)``, expects the prior to over-state the truth's contrast (its slope 0.4 +- 0.3): a prior
that is the truth plus an independent error does (regression dilution). ``1 + delta < 1``
says the prior over-states the truth's contrast and flattens it everywhere: a zero-mean GP
alone corrects a prior only near its samples. The trend is always used
(``closed_loop.trend_select=always``, default); with ``evidence`` the fit chooses, per
(element, sensor) and round, whether it is (an axis of the fit's grid; with a handful of
samples it often is not), "not" meaning its coefficients held at their prior mean ``mu``.

The sensors of one element share part of the trend (``closed_loop.trend_shared`` = ``rho``):
one prior source (an orbital map, say) is over- or under-confident for all of a robot's maps
alike, and a single robot takes a handful of samples per sensor, too few to learn a slope per
map. Pair ``(e, i)``'s coefficients are ``mu + beta_0 + e_i`` with ``beta_0 ~ N(0, rho b)``
common to element ``e``'s sensors and ``e_i ~ N(0, (1 - rho) b)`` its own, so each pair's prior is
unchanged and ``rho = 0`` is independent pairs. Given ``beta_0`` the pairs are independent, and
the posterior is exact in two stages: every pair's posterior with ``e_i`` marginalised and what
its samples say about ``beta_0``, then ``beta_0``'s posterior from all of the element's sensors
and each pair's shift by it (:func:`ergosense.belief.exact.shared_trend`). The fit scores each
pair alone, with its marginal prior ``b``. The
``exact`` route (default) is :func:`ergosense.belief.exact_grid_posterior` in float64 at every
cell centre; ``reduced_rank`` is the Hilbert-space GP
(:func:`ergosense.belief.reduced_rank_posterior`, additive residual with the configured
hyperparameters only, ``n_basis`` per axis, a ``margin`` of the domain against the mirror-wall
artefact of a Neumann basis). The exact route is the default: at the observation counts of a
mission (tens to low hundreds per element) it is no slower than a reduced-rank basis large enough
to match it, which needs a margin (``benchmarks/belief.py``).

Hyperparameters (``closed_loop.fit``, the default): every round, ``(l, s_f, s_n)`` maximise the
evidence plus a weak log-normal prior over the grid ``fit_length_scales x fit_kernel_sds x
fit_noise_factors * noise`` (:func:`ergosense.belief.selection.evidence_grid`):

    score = log p(r | X, l, s_f, s_n) - sum_h (log h - log h_0)^2 / (2 hyperprior_sd^2),

``h_0`` the configured ``length_scale``, ``kernel_sd`` and the sensor's nominal noise
(``closed_loop.fit_score=loo``: the leave-one-out log predictive density
:func:`ergosense.belief.selection.loo_grid` in place of the evidence, how well each sample is
predicted from the others; README, "Belief"). The prior
keeps a handful of samples from driving them to the grid's ends (a pair with one sample would
otherwise pick whatever ties first); ``hyperprior_sd = 0`` is plain maximum evidence. With
``fit_pool`` the evidence is summed over all elements of the batch, sensor by sensor (one
hyperparameter set per sensor and cell: more data per choice, but an element's belief then depends
on the other elements). The evidence is that of at most ``fit_max_points`` observations per
element, spread evenly over the mission so far (the posterior uses all of them): the fit costs
``O(fit_max_points^3)`` per length scale however many samples there are. Before the first
observation the configured values hold. The chosen
values are reported (``length_scale``, ``kernel_sd``, ``noise_sd``, ``trend``, ``(E, N)``
each).

The planning map of a round (``closed_loop.map``) is the belief's map (``mean``), ``ucb`` = map +
``kappa`` sd, or ``explore``: the mixture ``(1 - w_r) mean / |mean| + w_r var / |var|`` of the
map and its posterior variance, each normalised to unit mass and rescaled to the map's mass, with
``w_r = explore_weight (1 - r / (R - 1))`` falling to 0 by the last round (ergodic exploration of
the belief's uncertainty, weighted by where the map is; the metric's error from a cell grows with
the map's variance there). Every planning map is clipped below at ``floor`` times its maximum.
"""

from __future__ import annotations

import numpy as np
import torch

from ..belief import ExactGridPosterior, GridPosterior, exact_grid_posterior, reduced_rank_posterior
from ..belief.exact import shared_trend
from ..belief.groups import compact, count_groups
from ..belief.reduced_rank import grid_centres
from ..belief.selection import evidence_grid, loo_grid
from .measurement import Observations, map_values
from .settings import MissionSettings


class MapBelief:
    """Posterior maps of ``prior`` ``(E, N, G1, G2)`` given observations (module docstring).

    Args:
        prior: ``(E, N, G1, G2)``; scale: ``(E, N)`` the maps' scales; noise: ``(N,)`` nominal
            relative noise stds; lengths: the domain's side lengths.
    """

    def __init__(self, prior: torch.Tensor, scale: torch.Tensor, noise, settings: MissionSettings,
                 lengths, rounds: int = 1):
        self.prior = prior.to(torch.float64)
        self.scale = scale.to(torch.float64)  # (E, N)
        self.settings = settings
        self.rounds = int(rounds)
        self.lengths = tuple(float(v) for v in lengths)
        E, N, G1, G2 = prior.shape
        rel = torch.as_tensor(noise, dtype=torch.float64).clamp_min(settings.noise_floor)
        self.nominal_noise = rel[None, :].expand(E, N).clone()  # relative to the scale
        self.centres = grid_centres((G1, G2), self.lengths)
        self.length_scale = torch.full((E, N), settings.length_scale, dtype=torch.float64)
        self.kernel_sd = torch.full((E, N), settings.kernel_sd, dtype=torch.float64)
        self.noise_sd = self.nominal_noise.clone()  # relative to the scale
        self.trend_on = torch.full((E, N), bool(settings.trend))
        self.trend_coef = self._trend_mean().expand(E * N, 2).clone()  # (alpha, delta) means
        self._feature_mean = torch.zeros(E * N, dtype=torch.float64)
        self._feature_mean = self._feature(self.prior.reshape(E * N, G1, G2),
                                           torch.arange(E * N)).mean(dim=(-2, -1))

    # residuals in the GP's units ------------------------------------------------------------
    def _offset(self, index):
        return self.settings.log_offset * self.scale.reshape(-1)[index]

    def _targets(self, obs: Observations, mean_train: torch.Tensor, index):
        """``(r, D)`` ``(b, n)``: residuals in the GP's units and noise weights (the noise
        variance of ``r_p`` is ``s_n^2 D_p``, ``s_n`` relative)."""
        scale = self.scale.reshape(-1)[index][:, None]
        if self.settings.residual == "additive":
            return (obs.y - mean_train) / scale, torch.ones_like(obs.y)
        c = self._offset(index)[:, None]
        t = obs.y.clamp_min(0.0) + c
        base = mean_train + c
        at = t if self.settings.noise_weight == "observation" else base
        return torch.log(t / base), (scale / at).square()

    # the trend ------------------------------------------------------------------------------
    def _feature(self, values, index):
        """The trend's slope feature of prior values ``(b, ...)`` of pairs ``index``: the log
        prior ``log(m + c)`` (``log`` residual) or ``m / S`` (``additive``), centred on its grid
        mean (module docstring)."""
        shape = (-1,) + (1,) * (values.ndim - 1)
        if self.settings.residual == "additive":
            f = values / self.scale.reshape(-1)[index].reshape(shape)
        else:
            f = torch.log(values + self._offset(index).reshape(shape))
        return f - self._feature_mean[index].reshape(shape)

    def _weight(self, values, index):
        """Where the trend acts: ``m / (m + c)`` for the ``log`` residual (a factor's error
        of a map vanishes where the map does, so the trend leaves its empty regions empty),
        1 for ``additive``."""
        if self.settings.residual == "additive":
            return torch.ones_like(values)
        shape = (-1,) + (1,) * (values.ndim - 1)
        return values / (values + self._offset(index).reshape(shape))

    def _trend_train(self, mean_train, index) -> torch.Tensor:
        """``(b, n, 2)`` trend features (1, slope feature) at the observations."""
        w = self._weight(mean_train, index)
        return torch.stack([w, w * self._feature(mean_train, index)], -1)

    def _trend_grid(self, index) -> torch.Tensor:
        """``(b, 2, G1, G2)`` trend features on the grid."""
        prior = self.prior.reshape(-1, *self.prior.shape[-2:])[index]
        w = self._weight(prior, index)
        return torch.stack([w, w * self._feature(prior, index)], 1)

    def _trend_mean(self) -> torch.Tensor:
        """``(2,)`` the prior means of the offset and the slope deviation."""
        return torch.as_tensor(self.settings.trend_mean, dtype=torch.float64)

    def _detrended(self, r, mean_train, index):
        """Residuals ``r`` ``(b, n)`` less the trend at its prior mean, ``H mu`` (the GP and
        the marginalised coefficients then hold the deviation from it)."""
        if not self.settings.trend:
            return r
        return r - self._trend_train(mean_train, index) @ self._trend_mean()

    def _trend_var(self, b: int, index=None) -> torch.Tensor:
        """``(b, 2)`` prior variances of the offset and the slope deviation; with ``index``,
        of those pairs, ``1e-12`` where their fit chose no trend (``A = diag(b)^-1`` then pins
        the coefficients at 0)."""
        sd = torch.as_tensor(self.settings.trend_sd, dtype=torch.float64)
        var = sd.square()[None].expand(b, 2)
        if index is None:
            return var
        return torch.where(self.trend_on.reshape(-1)[index, None], var, 1e-12)

    # hyperparameters ------------------------------------------------------------------------
    def _candidates(self, index):
        s = self.settings
        ell = torch.as_tensor(s.fit_length_scales, dtype=torch.float64)
        ksd = torch.as_tensor(s.fit_kernel_sds, dtype=torch.float64)
        factors = torch.as_tensor(s.fit_noise_factors, dtype=torch.float64)
        noise = self.nominal_noise.reshape(-1)[index][:, None] * factors  # (b, V)
        return ell, ksd, noise.clamp_min(s.noise_floor)

    def _log_hyperprior(self, index) -> torch.Tensor:
        """``(b, L, S, V)`` log-normal prior of the candidates (module docstring); 0 without."""
        s = self.settings
        ell, ksd, noise = self._candidates(index)
        if s.hyperprior_sd == 0:
            return torch.zeros(len(index), len(ell), len(ksd), noise.shape[1],
                               dtype=torch.float64)
        h = s.hyperprior_sd
        pl = -(torch.log(ell / s.length_scale)).square() / (2 * h * h)
        ps = -(torch.log(ksd / s.kernel_sd)).square() / (2 * h * h)
        pn = -(torch.log(noise / self.nominal_noise.reshape(-1)[index][:, None])).square() / (
            2 * h * h)
        return pl[None, :, None, None] + ps[None, None, :, None] + pn[:, None, None, :]

    def fit(self, groups) -> None:
        """Choose ``(l, s_f, s_n)`` per (element, sensor), or per sensor pooled over the batch
        (module docstring). ``groups``: ``[(index (b,), Observations, mean_train (b, n))]``."""
        E, N = self.scale.shape
        ell, ksd, _ = self._candidates(torch.arange(E * N))
        V = len(self.settings.fit_noise_factors)
        choose = self.settings.trend and self.settings.trend_select == "evidence"
        n_trend = 2 if choose else 1  # (without, with the trend) or as configured
        score = torch.zeros(E * N, len(ell), len(ksd), V, n_trend, dtype=torch.float64)
        seen = torch.zeros(E * N, dtype=torch.bool)
        for index, group, mean_train in groups:
            r, D = self._targets(group, mean_train, index)
            r = self._detrended(r, mean_train, index)
            H = self._trend_train(mean_train, index)
            x, r, D, H, mask = _spread_subset(self.settings.fit_max_points, group.mask, group.x,
                                              r, D, H)
            _, _, noise = self._candidates(index)
            trend = (H, self._trend_var(len(index))) if self.settings.trend else None
            grid_score = loo_grid if self.settings.fit_score == "loo" else evidence_grid
            evidence = grid_score(x, r, mask, length_scales=ell, signal_sds=ksd,
                                  noise_sds=noise, noise_weight=D, trend=trend,
                                  with_and_without=choose)
            if not choose:
                evidence = evidence[..., None]
            score[index] = evidence  # (b, L, S, V, n_trend)
            seen[index] = group.mask.any(1)
        if self.settings.fit_pool:
            per_sensor = score.reshape(E, N, *score.shape[1:]).sum(0)
            score = per_sensor[None].expand(E, *per_sensor.shape).reshape(score.shape)
            seen = seen.reshape(E, N).any(0)[None].expand(E, N).reshape(-1)
        score = score + self._log_hyperprior(torch.arange(E * N))[..., None]
        best = score.reshape(E * N, -1).argmax(-1)
        li, rest = best // (len(ksd) * V * n_trend), best % (len(ksd) * V * n_trend)
        si, rest = rest // (V * n_trend), rest % (V * n_trend)
        vi, ti = rest // n_trend, rest % n_trend
        _, _, noise = self._candidates(torch.arange(E * N))
        pick = torch.arange(E * N)[seen]
        self.length_scale.view(-1)[pick] = ell[li[seen]]
        self.kernel_sd.view(-1)[pick] = ksd[si[seen]]
        self.noise_sd.view(-1)[pick] = noise[pick, vi[seen]]
        if choose:
            self.trend_on.view(-1)[pick] = ti[seen] == 1

    # posterior ------------------------------------------------------------------------------
    def posterior(self, obs: Observations) -> tuple[torch.Tensor, torch.Tensor]:
        """``(map, sd)``, each ``(E, N, G1, G2)`` float64, given ``obs`` (``B = E N``); fits the
        hyperparameters first when ``closed_loop.fit``. The exact route runs by groups of
        similar observation counts (:mod:`ergosense.belief.groups`)."""
        E, N, G1, G2 = self.prior.shape
        B = E * N
        prior = self.prior.reshape(B, G1, G2)
        scale = self.scale.reshape(B)
        if self.settings.belief != "exact":
            sf2 = (self.kernel_sd * self.scale).reshape(B) ** 2
            post = reduced_rank_posterior(
                prior, obs.x, obs.y, obs.mask, n_basis=self.settings.n_basis,
                length_scale=self.settings.length_scale, signal_var=sf2,
                noise_var=(self.noise_sd * self.scale).reshape(B) ** 2, lengths=self.lengths,
                margin=self.settings.margin)
            return _as_maps(post, (E, N, G1, G2))
        mask, x, y = compact(obs.mask, obs.x, obs.y)
        groups = []
        for index, n in count_groups(mask):
            group = Observations(x[index, :n], y[index, :n], mask[index, :n])
            groups.append((index, group, map_values(prior[index], group.x, self.lengths)))
        if self.settings.fit:
            self.fit(groups)
        g_mean = torch.zeros(B, G1, G2, dtype=torch.float64)
        share = self.settings.trend_shared if self.settings.trend else 0.0
        G = self._trend_grid(torch.arange(B)) if self.settings.trend else None
        g_var = self._prior_var(1.0 - share, G)  # the shared part's variance comes back below
        if self.settings.trend:  # G: each group's rows read, then overwritten by its posterior's
            g_mean += (G * self._trend_mean()[:, None, None]).sum(1)  # the trend's prior mean
            J = torch.zeros(B, 2, 2, dtype=torch.float64)
            j = torch.zeros(B, 2, dtype=torch.float64)
            beta = torch.zeros(B, 2, dtype=torch.float64)
            shrink = torch.eye(2, dtype=torch.float64).expand(B, 2, 2).clone()
        for index, group, mean_train in groups:
            r, D = self._targets(group, mean_train, index)
            r = self._detrended(r, mean_train, index)
            trend = ((self._trend_train(mean_train, index), G[index],
                      self._trend_var(len(index), index) * (1.0 - share))
                     if self.settings.trend else None)
            out = exact_grid_posterior(
                group.x, r, group.mask, self.centres,
                length_scale=self.length_scale.reshape(B)[index],
                signal_var=self.kernel_sd.reshape(B)[index] ** 2,
                noise_var=self.noise_sd.reshape(B)[index, None] ** 2 * D,
                mean_train=torch.zeros_like(r), prior_map=torch.zeros_like(prior[index]),
                trend=trend, trend_information=self.settings.trend)
            g_mean[index] += out[0]
            g_var[index] = out[1]
            if self.settings.trend:
                G[index], J[index], j[index], beta[index], shrink[index] = out[2]
        if self.settings.trend:
            m0 = torch.zeros(B, 2, dtype=torch.float64)
            if share > 0:  # the trend's shared part: one per element, over its sensors
                members = torch.where(self.trend_on.reshape(B), torch.arange(B) // N, -1)
                mean_shift, var_shift, m0 = shared_trend(G, J, j, members,
                                                         self._trend_var(1)[0] * share)
                g_mean += mean_shift
                g_var += var_shift
            self.trend_coef = self._trend_mean() + beta + (shrink @ m0[..., None])[..., 0]
        if self.settings.residual == "additive":
            post = ExactGridPosterior(prior + scale[:, None, None] * g_mean,
                                      scale[:, None, None] * g_var.sqrt())
        else:
            base = prior + self._offset(torch.arange(B))[:, None, None]
            post = ExactGridPosterior(
                base * torch.exp(g_mean) - (base - prior),
                base * torch.exp(g_mean + g_var / 2) * torch.expm1(g_var).clamp_min(0).sqrt())
        return _as_maps(post, (E, N, G1, G2))

    def _prior_var(self, trend_factor: float = 1.0, features=None) -> torch.Tensor:
        """``(E N, G1, G2)`` the residual's variance before any observation: ``s_f^2``, plus
        the trend's ``w^2 (b_0 + b_1 h(x)^2)`` (times ``trend_factor``); ``features``: the
        grid's trend features ``(E N, 2, G1, G2)`` (:meth:`_trend_grid`) where already built."""
        E, N, G1, G2 = self.prior.shape
        var = (self.kernel_sd.reshape(-1) ** 2)[:, None, None].expand(E * N, G1, G2).clone()
        if self.settings.trend:
            index = torch.arange(E * N)
            features = self._trend_grid(index) if features is None else features
            var += trend_factor * (self._trend_var(E * N, index)[:, :, None, None]
                                   * features.square()).sum(1)
        return var

    def prior_sd(self) -> torch.Tensor:
        """The belief's sd before any observation, ``(E, N, G1, G2)``."""
        v = self._prior_var().reshape(self.prior.shape)
        if self.settings.residual == "additive":
            return v.sqrt() * self.scale[..., None, None]
        base = self.prior + self.settings.log_offset * self.scale[..., None, None]
        return base * torch.exp(v / 2) * torch.expm1(v).sqrt()

    def planning_maps(self, mean: torch.Tensor, sd: torch.Tensor, round_: int = 0
                      ) -> torch.Tensor:
        """The maps round ``round_`` plans on, ``(E, N, G1, G2)`` (module docstring)."""
        s = self.settings
        m = mean.clamp_min(0.0)
        if s.map == "ucb":
            m = m + s.kappa * sd
        elif s.map == "explore":
            w = s.explore_weight * (1.0 - round_ / max(self.rounds - 1, 1))
            mass = m.sum(dim=(-2, -1), keepdim=True).clamp_min(1e-12)
            var = sd.square()
            info = var / var.sum(dim=(-2, -1), keepdim=True).clamp_min(1e-300)
            m = (1.0 - w) * m + w * mass * info
        top = m.amax(dim=(-2, -1), keepdim=True).clamp_min(1e-12)
        return torch.maximum(m, s.floor * top)

    def hyperparameters(self) -> dict:
        """The current ``length_scale``, ``kernel_sd`` and ``noise_sd`` (relative), whether the
        trend is used, and the trend's learnt coefficients (posterior means, the shared part
        included): ``trend_offset`` ``alpha`` and ``trend_slope`` ``1 + delta``, the slope of
        the belief's log map on the log prior where the map is (``additive``: of the map on
        the prior); ``(E, N)`` numpy arrays."""
        E, N = self.scale.shape
        coef = self.trend_coef.reshape(E, N, 2).numpy()
        if not self.settings.trend or self.settings.belief != "exact":
            coef = np.full((E, N, 2), np.nan)  # no trend in the model
        return {"length_scale": self.length_scale.numpy().copy(),
                "kernel_sd": self.kernel_sd.numpy().copy(),
                "noise_sd": self.noise_sd.numpy().copy(),
                "trend": self.trend_on.numpy() & (self.settings.belief == "exact"),  # only
                # the exact belief models a trend
                "trend_offset": coef[..., 0].copy(), "trend_slope": 1.0 + coef[..., 1]}

    def errors(self, mean: torch.Tensor, sd: torch.Tensor, truth: torch.Tensor):
        """Belief RMSE against the true maps and mean posterior sd on the grid, both relative to
        the scale: ``(E, N)`` each."""
        rmse = ((mean - truth.to(torch.float64)) ** 2).mean(dim=(-2, -1)).sqrt()
        return rmse / self.scale, sd.mean(dim=(-2, -1)) / self.scale


def _as_maps(post: GridPosterior, shape) -> tuple[torch.Tensor, torch.Tensor]:
    """A grid posterior's ``(mean, sd)`` as ``shape`` ``(E, N, G1, G2)`` maps."""
    mean, sd = post.predict_grid(sd=True)
    return mean.reshape(shape), sd.reshape(shape)


def _spread_subset(limit: int, mask: torch.Tensor, *values: torch.Tensor):
    """At most ``limit`` of each row's real points, spread evenly over their order (rows of
    ``mask`` ``(b, n)`` hold their real points first, :func:`~ergosense.belief.groups.compact`):
    point ``floor(j c / limit)`` for ``j < limit`` of a row with ``c > limit`` points. Returns
    ``(*values, mask)`` cut to ``min(n, limit)`` columns."""
    b, n = mask.shape
    if n <= limit:
        return (*values, mask)
    counts = mask.sum(1, keepdim=True)  # (b, 1)
    j = torch.arange(limit)[None, :]
    pick = torch.where(counts > limit, (j * counts) // limit, j).clamp_max(n - 1)  # (b, limit)
    out = [v.gather(1, pick.reshape(b, limit, *([1] * (v.ndim - 2))).expand(
        b, limit, *v.shape[2:])) for v in values]
    return (*out, j < counts)


def relative_rmse(estimate: torch.Tensor, truth: torch.Tensor, scale: torch.Tensor):
    """RMSE of ``estimate`` against ``truth`` on the grid relative to ``scale``: ``(E, N)`` from
    ``(E, N, G1, G2)`` maps and ``(E, N)`` scales."""
    err = (estimate.to(torch.float64) - truth.to(torch.float64)).square()
    return err.mean(dim=(-2, -1)).sqrt() / scale.to(torch.float64)

