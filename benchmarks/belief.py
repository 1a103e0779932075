"""GP belief routes for the closed loop: reduced-rank GP vs exact GP vs GPyTorch (hand-run).

Workload: B = 75 elements (25 setups x 3 objective maps) on the 64 x 64 grid of the unit square.
Each element has a prior map (a sum of Gaussian peaks) and a true map (the prior with its peaks
moved and rescaled); it observes the true map plus noise at 10..100 uniform random points (a
different count per element, padded to 100 with a mask). Fixed hyperparameters: SE kernel,
``l = 0.1``, ``s_f^2 = 0.05``, ``s_n^2 = 1e-3``. One "update + grid prediction" conditions every
element on its observations and returns the posterior mean and standard deviation on the grid.

Routes:

* ``reduced-rank K``: :func:`ergosense.belief.reduced_rank_posterior` with ``K`` basis functions
  per axis, then ``predict_grid()`` (float64; one float32 row). Margin 0 is the planner's own
  basis; margin ``3 l`` the basis of the box enlarged by ``3 l`` on every side.
* ``exact``: :func:`ergosense.belief.exact_posterior` (float64), the reference for the error
  columns.
* ``gpytorch``: GPyTorch's batched exact GP (if installed), float64, the same kernel and
  hyperparameters, ``fast_pred_var`` and the other fast computations off (Cholesky solves). It has
  no masks: padded points get a noise variance of 1e12 and a residual of 0, so they contribute
  about 1e-15. Its eval path builds the joint (train + query) kernel densely, so the 4096 queries
  go in chunks of ``GPYTORCH_CHUNK`` (the fastest of 128..1024 here; all 4096 at once took 26 s).

Errors are ``|route - exact|`` over all 75 x 64 x 64 cells, and over the interior cells at least
``3 l = 0.3`` from the walls (without a margin the reduced-rank kernel is the Neumann kernel,
which differs from the stationary one near the walls). A second table times one closed-loop
round (20 new observations per element on top of ``n - 20``, then the grid prediction) as the
observation count grows.

Run from the repository root: ``python benchmarks/belief.py [--quick] [--out FILE]``. One thread;
times are the best of the repeats, wall clock.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import subprocess
import time
from pathlib import Path

import numpy as np
import torch

from ergosense.belief import exact_posterior, lookup_map, reduced_rank_posterior

G = 64
SETUPS, MAPS = 25, 3
B = SETUPS * MAPS
ELL, SF2, SN2 = 0.1, 0.05, 1e-3
N_MIN, N_MAX = 10, 100
#: Margin of the enlarged-box rows (3 l) and the distance from the walls of the "interior" cells.
MARGIN, INTERIOR = 3 * ELL, 3 * ELL
#: GPyTorch evaluates the joint (train + query) kernel densely: queries go in chunks of this size.
GPYTORCH_CHUNK = 128


def _machine() -> str:
    cpu = platform.processor() or "unknown CPU"
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=5).stdout
        cpu = next((ln.split(":", 1)[1].strip() for ln in out.splitlines()
                    if ln.lower().startswith("model name")), cpu)
    except (OSError, subprocess.SubprocessError):
        pass
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    return (f"{cpu}; {os.cpu_count()} cores (load {load}); Python {platform.python_version()}, "
            f"torch {torch.__version__}, numpy {np.__version__}, "
            f"{torch.get_num_threads()} thread; {_dt.datetime.now():%Y-%m-%d %H:%M}")


def _peaks(rng, centres, widths, amps, x1, x2):
    out = np.zeros((G, G))
    for c, w, a in zip(centres, widths, amps, strict=True):
        out += a * np.exp(-((x1[:, None] - c[0]) ** 2 + (x2[None, :] - c[1]) ** 2) / (2 * w**2))
    return out


def workload(seed: int = 0, n_min: int = N_MIN, n_max: int = N_MAX):
    """``prior (B, G, G)``, ``truth (B, G, G)``, ``x (B, n_max, 2)``, ``y``, ``mask``."""
    rng = np.random.default_rng(seed)
    x1 = x2 = (np.arange(G) + 0.5) / G
    prior, truth = np.empty((B, G, G)), np.empty((B, G, G))
    for b in range(B):
        P = int(rng.integers(2, 5))
        c = rng.uniform(0.1, 0.9, (P, 2))
        w = rng.uniform(0.05, 0.15, P)
        a = rng.uniform(0.5, 1.0, P)
        prior[b] = _peaks(rng, c, w, a, x1, x2)
        truth[b] = _peaks(rng, np.clip(c + rng.normal(0, 0.05, c.shape), 0, 1), w,
                          a * rng.uniform(0.7, 1.3, P), x1, x2)
    n = rng.integers(n_min, n_max + 1, B)
    x = rng.uniform(0.0, 1.0, (B, n_max, 2))
    mask = np.arange(n_max)[None, :] < n[:, None]
    t = torch.from_numpy(truth)
    xt = torch.from_numpy(x)
    y = lookup_map(t, xt, interpolation="bilinear") + np.sqrt(SN2) * torch.from_numpy(
        rng.standard_normal((B, n_max)))
    return torch.from_numpy(prior), t, xt, y, torch.from_numpy(mask)


def _grid_points():
    u = (torch.arange(G, dtype=torch.float64) + 0.5) / G
    pts = torch.stack(torch.meshgrid(u, u, indexing="ij"), -1).reshape(1, G * G, 2)
    return pts.expand(B, -1, -1)


def run_reduced_rank(prior, x, y, mask, K, dtype=torch.float64, margin=0.0):
    post = reduced_rank_posterior(prior.to(dtype), x.to(dtype), y.to(dtype), mask, n_basis=K,
                                  length_scale=ELL, signal_var=SF2, noise_var=SN2, dtype=dtype,
                                  margin=margin)
    mean, sd = post.predict_grid()
    return mean.double(), sd.double()


def run_exact(prior, x, y, mask):
    q = _grid_points()
    mean, var = exact_posterior(x, y, mask, q, length_scale=ELL, signal_var=SF2, noise_var=SN2,
                                mean_train=lookup_map(prior, x), mean_query=prior.reshape(B, -1))
    return mean.view(B, G, G), var.sqrt().view(B, G, G)


def make_gpytorch_runner():
    try:
        import gpytorch
    except ImportError:
        return None

    class BatchGP(gpytorch.models.ExactGP):
        def __init__(self, tx, ty, likelihood):
            super().__init__(tx, ty, likelihood)
            shape = torch.Size([tx.shape[0]])
            self.mean_module = gpytorch.means.ZeroMean(batch_shape=shape)
            self.covar_module = gpytorch.kernels.ScaleKernel(
                gpytorch.kernels.RBFKernel(batch_shape=shape), batch_shape=shape)

        def forward(self, z):
            return gpytorch.distributions.MultivariateNormal(self.mean_module(z),
                                                             self.covar_module(z))

    def run(prior, x, y, mask, chunk=GPYTORCH_CHUNK):
        resid = torch.where(mask, y - lookup_map(prior, x), 0.0)
        xp = torch.where(mask[..., None], x, 0.5)
        noise = torch.where(mask, SN2, 1e12).to(torch.float64)
        lik = gpytorch.likelihoods.FixedNoiseGaussianLikelihood(noise=noise,
                                                                batch_shape=torch.Size([B]))
        model = BatchGP(xp, resid, lik).double()
        model.covar_module.base_kernel.lengthscale = ELL
        model.covar_module.outputscale = SF2
        model.eval()
        lik.eval()
        with (torch.no_grad(), gpytorch.settings.fast_pred_var(False),
              gpytorch.settings.fast_computations(covar_root_decomposition=False, log_prob=False,
                                                  solves=False),
              gpytorch.settings.skip_posterior_variances(False)):
            means, variances = [], []
            for q in _grid_points().split(chunk, dim=1):
                f = model(q)
                means.append(f.mean)
                variances.append(f.variance)
        mean, var = torch.cat(means, dim=1), torch.cat(variances, dim=1)
        return prior + mean.view(B, G, G), var.clamp_min(0).sqrt().view(B, G, G)

    return run, gpytorch.__version__


def timed(fn, repeats):
    fn()  # warm-up
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def errors(a, ref, interior):
    d = (a - ref).abs()
    di = d[:, interior, :][:, :, interior]
    return d.max().item(), d.median().item(), di.max().item()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one repeat, no K = 32, no table 2")
    parser.add_argument("--out", type=Path, default=None, help="also write the tables here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    repeats = 1 if args.quick else 3
    prior, _, x, y, mask = workload()
    centres = (torch.arange(G) + 0.5) / G
    interior = (centres >= INTERIOR) & (centres <= 1 - INTERIOR)

    t_exact, (m_ref, s_ref) = timed(lambda: run_exact(prior, x, y, mask), repeats)
    rows = [("exact (ours)", "-", "-", "float64", t_exact, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))]
    gp = make_gpytorch_runner()
    if gp is not None:
        run_gp, gp_version = gp
        t, (m, s) = timed(lambda: run_gp(prior, x, y, mask), repeats)
        rows.append((f"GPyTorch {gp_version}", "-", "-", "float64", t,
                     errors(m, m_ref, interior), errors(s, s_ref, interior)))
    f64, f32 = torch.float64, torch.float32
    configs = [(16, 0.0, f64), (24, 0.0, f64), (24, 0.0, f32), (24, MARGIN, f64)]
    if not args.quick:
        configs += [(32, 0.0, f64), (32, MARGIN, f64)]
    grids = {}
    for K, margin, dtype in configs:
        reps = 1 if K >= 32 else repeats
        t, (m, s) = timed(lambda K=K, margin=margin, dtype=dtype: run_reduced_rank(
            prior, x, y, mask, K, dtype, margin), reps)
        grids[K, margin, dtype] = (m, s)
        rows.append(("reduced-rank", str(K), f"{margin:g}", str(dtype).replace("torch.", ""), t,
                     errors(m, m_ref, interior), errors(s, s_ref, interior)))
    d32 = [(a - b).abs().max().item()
           for a, b in zip(grids[24, 0.0, f32], grids[24, 0.0, f64], strict=True)]

    lines = [
        "# GP belief routes", "", _machine(), "",
        f"B = {B} elements, {G} x {G} grid, {N_MIN}..{N_MAX} observations each "
        f"(mean {mask.sum(1).double().mean():.0f}), SE kernel l = {ELL}, s_f^2 = {SF2} "
        f"(s_f = {SF2**0.5:.3f}), s_n^2 = {SN2}. Time: one update + grid mean and sd, best of "
        f"{repeats} (K = 32: 1). Errors: |route - exact| over all cells / interior cells "
        f"(>= {INTERIOR:g} from the walls).", "",
        "| route | K_gp | margin | dtype | time (s) | mean max | mean median | mean max interior "
        "| sd max | sd median | sd max interior |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, K, margin, dt, t, em, es in rows:
        lines.append(f"| {name} | {K} | {margin} | {dt} | {t:.3f} | {em[0]:.1e} | {em[1]:.1e} "
                     f"| {em[2]:.1e} | {es[0]:.1e} | {es[1]:.1e} | {es[2]:.1e} |")
    lines += ["", f"float32 vs float64, reduced-rank K = 24, margin 0: max |d mean| = "
              f"{d32[0]:.1e}, max |d sd| = {d32[1]:.1e}."]

    if not args.quick:
        lines += ["", "## One closed-loop round: 20 new observations per element, then the grid",
                  "", "Exact refits on all n; the reduced-rank posterior already holds n - 20 and "
                  "adds 20 (`update`). Best of 2.", "",
                  "| n per element | exact (s) | reduced-rank 16 (s) | reduced-rank 24 (s) |",
                  "|---|---|---|---|"]
        for n in (20, 100, 400):
            p, _, xs, ys, ms = workload(seed=1, n_min=n, n_max=n)
            t_ex, _ = timed(lambda p=p, xs=xs, ys=ys, ms=ms: run_exact(p, xs, ys, ms), 2)
            cells = []
            for K in (16, 24):
                base = reduced_rank_posterior(p, xs[:, : n - 20], ys[:, : n - 20], None,
                                              n_basis=K, length_scale=ELL, signal_var=SF2,
                                              noise_var=SN2)

                def step(base=base, new_x=xs[:, n - 20 :], new_y=ys[:, n - 20 :]):
                    return base.update(new_x, new_y).predict_grid()

                cells.append(timed(step, 2)[0])
            lines.append(f"| {n} | {t_ex:.3f} | {cells[0]:.3f} | {cells[1]:.3f} |")
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
