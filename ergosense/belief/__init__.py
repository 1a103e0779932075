"""Gaussian-process beliefs over objective maps, learnt from noisy point samples.

* :mod:`ergosense.belief.reduced_rank`: the reduced-rank GP of Solin & Sarkka ("Hilbert space
  methods for reduced-rank Gaussian process regression", Statistics and Computing 2020) in the
  planner's Neumann cosine basis, batched over (setup, objective) elements, with incremental
  updates, grid predictions and the posterior coefficients in the planner's basis.
* :mod:`ergosense.belief.protocol`: :class:`GridPosterior`, what both beliefs give the
  planner (the grid posterior's mean and sd).
* :mod:`ergosense.belief.exact`: batched exact GP regression (float64), and
  :func:`posterior_variance`, a single-set posterior variance.
* :mod:`ergosense.belief.selection`: scores of hyperparameter candidates, the evidence
  (:func:`evidence_grid`) and the leave-one-out fit (:func:`loo_grid`).
"""

from ergosense.belief.exact import (
    exact_grid_posterior,
    exact_posterior,
    kernel_matrix,
    log_marginal_likelihood,
    posterior_variance,
)
from ergosense.belief.protocol import ExactGridPosterior, GridPosterior
from ergosense.belief.reduced_rank import (
    INTERPOLATIONS,
    KERNELS,
    ReducedRankPosterior,
    cosine_table,
    grid_centres,
    lookup_map,
    reduced_rank_posterior,
    reduced_rank_prior,
    spectral_density,
    truncated_kernel,
)

__all__ = [
    "ExactGridPosterior",
    "GridPosterior",
    "INTERPOLATIONS",
    "KERNELS",
    "ReducedRankPosterior",
    "cosine_table",
    "exact_grid_posterior",
    "exact_posterior",
    "grid_centres",
    "kernel_matrix",
    "log_marginal_likelihood",
    "lookup_map",
    "posterior_variance",
    "reduced_rank_posterior",
    "reduced_rank_prior",
    "spectral_density",
    "truncated_kernel",
]
