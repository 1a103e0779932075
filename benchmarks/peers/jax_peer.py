"""A JAX peer of the engine's two optimisation problems, for side-by-side benchmarks.

Pure functions, numpy in and numpy out, with the whole optimisation (every Adam step of every
setup) compiled by XLA as one ``lax.scan`` over the iterations of a ``vmap`` over the setups.
Setups share no parameters and Adam is element-wise, so differentiating the sum of the per-setup
losses (what the torch engine does) and mapping the per-setup gradient over the batch (what is
done here) give the same updates.

Shapes are batch-major: ``S`` setups, ``M`` agents (padded; ``agent_mask`` marks the real ones),
``T`` time steps, ``N`` sensors (objectives), ``K x K`` wave numbers. The per-setup helpers take
the same arrays without the leading ``S`` axis.

The mathematics, per setup, with ``M_r`` real agents:

- dynamics (single integrator): ``u = u_max v / sqrt(1 + |v|^2)``, ``x_0 = start``,
  ``x_{t+1} = x_t + u_t dt``; ``v`` ``(M, T-1, 2)``, ``x`` ``(M, T, 2)``;
- basis: ``F_k(x) = cos(k1 pi x1 / L1) cos(k2 pi x2 / L2) / h_k`` with
  ``h_k = prod_d sqrt(L_d (1 if k_d == 0 else 1/2))``, metric weights
  ``Lambda_k = (1 + |k|^2)^(-3/2)``;
- pooled coefficients of non-negative weights ``w`` ``(M, T)``:
  ``c_k(w) = sum_{m,t} w[m,t] F_k(x[m,t]) / sum_{m,t} w[m,t]`` (``c = 0`` where ``sum w = 0``);
- ergodic metric ``Phi(c, xi) = sum_k Lambda_k (c_k - xi_k)^2``;
- boundary ``B(x) = sum_{real m, t, d} (x - clamp(x, 0, L))^2 / (M_r T)``;
- plain objective ``Phi(c(1_real), xi') + boundary_weight B(x)``;
- MO-SS-E objective, with ``lambda = softmax(z masked to onboard sensors + "none")[..., :N]``::

      J = sum_i Phi(c(lambda_i), xi_i) + beta sum lambda / (M_r T) + Phi(c(1_real), xi')
          + budget_weight budget + boundary_weight B(x),

  ``budget = mean_{i: q_i > 0} ((sum lambda_i - q_i) / max(q_i, 1))^2`` for per-sensor targets
  ``q``, else ``(sum lambda / n - 1)^2`` for the team's sample count ``n``.

The optimiser is Adam with ``torch.optim.Adam``'s defaults (``beta1 = 0.9``, ``beta2 = 0.999``,
``eps = 1e-8`` added outside the square root, bias-corrected; ``optax.adam`` computes the same
update), one learning rate for ``v`` and another for the sensing logits ``z``. Not covered: the
engine's per-setup divergence guard (a non-finite setup is not frozen here), the control-effort
and decision-entropy terms (weight 0 in the engine's defaults), a softmax temperature other than
1, several sensors at a time (``one_sensor_at_a_time=False``) and the double integrator. Padded
agents get a zero gradient and keep their initial ``v`` (the engine, solving by team size,
reports them at their start with ``v = 0``; its ``grouped=False`` path matches the peer).

Compilation happens once per factory arguments, input shapes and dtype. ``make_plain_solver`` and
``make_mosse_solver`` return the jitted callables, so a benchmark can time the compile on its own
(``solver.lower(*args).compile()``, with ``args`` from :func:`plain_args` / :func:`mosse_args`)
and then the run; :func:`plain_solve` and :func:`mosse_solve` compile on their first call for a
shape and reuse the executable afterwards.

float32 by default. float64 needs ``jax.config.update("jax_enable_x64", True)`` before any array
is made.

One core: ``XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"``
does not hold XLA's CPU runtime to one thread (unpinned on two cores it runs at about 1.7 s of
process CPU per second of wall time); pinning the process to one core before jax starts
(``os.sched_setaffinity``, ``taskset -c 0``) does, as ``benchmarks/peers.py`` does.

``trig`` picks the cosine of the basis tables: ``"xla"`` (default) is ``jnp.cos``, which XLA's
CPU backend evaluates at about 9 ns per float32 element (torch's vectorised cosine: about 0.5 ns),
and whose tables XLA's fusion recomputes inside several consumers of the gradient; ``"poly"`` is
:func:`cos_poly`, a branch-free float32 range reduction and polynomial that XLA vectorises
(absolute error below 1e-7, against 3e-8 for ``jnp.cos``). Both give the same objective to
float32 rounding; in float64 ``"poly"`` falls back to ``jnp.cos``.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

BETA1 = 0.9
BETA2 = 0.999
EPS = 1e-8


# --------------------------------------------------------------------------- per-setup math


def axis_tables(K: int, lengths: tuple[float, float], dtype) -> tuple[np.ndarray, ...]:
    """``(omega1, inv_h1, omega2, inv_h2)``, each ``(K,)``: ``omega_{d,k} = k pi / L_d`` and
    ``1 / h_{d,k}`` with ``h_{d,k} = sqrt(L_d (1 if k == 0 else 1/2))`` (``h_k = h_{1,k1}
    h_{2,k2}``), in ``dtype``."""
    dtype = np.dtype(dtype)
    out = []
    for length in lengths:
        omega = np.arange(K, dtype=dtype) * dtype.type(math.pi / length)
        h = np.full(K, math.sqrt(length / 2.0))
        h[0] = math.sqrt(length)
        out += [omega, (1.0 / h).astype(dtype)]
    return tuple(out)


def metric_weights(K: int, dtype) -> np.ndarray:
    """``Lambda_k = (1 + |k|^2)^(-3/2)`` on the ``K x K`` wave-number grid: ``(K, K)``."""
    k = np.arange(K, dtype=np.float64)
    return ((1.0 + k[:, None] ** 2 + k[None, :] ** 2) ** -1.5).astype(dtype)


# Cody-Waite split of pi/2 (float32) and minimax coefficients of sin and cos on [-pi/4, pi/4]
_PIO2 = (1.5703125, 4.837512969970703125e-4, 7.54978995489188216e-8)
_SIN = (-1.6666654611e-1, 8.3321608736e-3, -1.9515295891e-4)
_COS = (4.166664568298827e-2, -1.388731625493765e-3, 2.443315711809948e-5)


def sincos_poly(theta: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(sin(theta), cos(theta))`` for float32 ``theta`` of any shape, without branches.

    ``theta = j pi/2 + r`` with ``j = round(2 theta / pi)`` and ``r`` in ``[-pi/4, pi/4]``
    (three-part Cody-Waite reduction, accurate for ``|theta| < 8192``; here ``|theta| <= K pi
    |x| / L`` stays far below), then degree-7 / degree-8 minimax polynomials for ``sin r`` and
    ``cos r`` and the quadrant ``j mod 4`` picks signs and which of the two. float64 input is
    passed to ``jnp.sin`` / ``jnp.cos``.
    """
    if theta.dtype != jnp.float32:
        return jnp.sin(theta), jnp.cos(theta)
    f = np.float32
    j = jnp.round(theta * f(2.0 / math.pi))
    r = ((theta - j * f(_PIO2[0])) - j * f(_PIO2[1])) - j * f(_PIO2[2])
    z = r * r
    sin_r = r + r * z * (f(_SIN[0]) + z * (f(_SIN[1]) + z * f(_SIN[2])))
    cos_r = f(1.0) - f(0.5) * z + z * z * (f(_COS[0]) + z * (f(_COS[1]) + z * f(_COS[2])))
    q = j.astype(jnp.int32) & 3
    odd = (q & 1) == 1
    sin_t = jnp.where(odd, cos_r, sin_r)
    cos_t = jnp.where(odd, sin_r, cos_r)
    return jnp.where(q >= 2, -sin_t, sin_t), jnp.where((q == 1) | (q == 2), -cos_t, cos_t)


@jax.custom_jvp
def cos_poly(theta: jax.Array) -> jax.Array:
    """``cos(theta)`` by :func:`sincos_poly`, with derivative ``-sin(theta)`` from the same
    reduction. Any shape."""
    return sincos_poly(theta)[1]


@cos_poly.defjvp
def _cos_poly_jvp(primals, tangents):
    (theta,), (dtheta,) = primals, tangents
    sin_t, cos_t = sincos_poly(theta)
    return cos_t, -sin_t * dtheta


TRIG = {"xla": jnp.cos, "poly": cos_poly}


def _cosine(trig: str):
    if trig not in TRIG:
        raise ValueError(f"unknown trig {trig!r}; expected one of {sorted(TRIG)}")
    return TRIG[trig]


def bounded_controls(v: jax.Array, u_max: float) -> jax.Array:
    """``u = u_max v / sqrt(1 + |v|^2)``; ``v`` and ``u`` of shape ``(..., 2)``."""
    sq = v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1]
    return v * (u_max * lax.rsqrt(1.0 + sq))[..., None]


def rollout(start: jax.Array, v: jax.Array, dt: float, u_max: float) -> jax.Array:
    """Single integrator ``x_{t+1} = x_t + u_t dt`` from ``x_0 = start``.

    Args:
        start: ``(M, 2)`` start positions.
        v: ``(M, T-1, 2)`` free control parameters.
    Returns:
        ``(M, T, 2)`` positions.
    """
    steps = bounded_controls(v, u_max) * dt
    return jnp.concatenate([start[:, None], start[:, None] + jnp.cumsum(steps, axis=1)], axis=1)


def pooled_metric(x: jax.Array, w: jax.Array, xi: jax.Array, tables: tuple[np.ndarray, ...],
                  lam_k: np.ndarray, cos=jnp.cos) -> jax.Array:
    """``Phi(c(w_c), xi_c)`` for every weight channel ``c`` of one setup's team.

    ``c_k(w_c) = sum_p w_c[p] F_k(x_p) / sum_p w_c[p]`` over the team's points ``p = (m, t)``
    (``c = 0`` for a channel of zero total weight), computed separably as
    ``R = (w (x) f) g^T`` with the per-axis tables ``f_k(x_1) = cos(omega_{1,k} x_1) / h_{1,k}``
    and ``g_l(x_2) = cos(omega_{2,l} x_2) / h_{2,l}``.

    Args:
        x: ``(M, T, 2)`` positions.
        w: ``(C, M, T)`` non-negative weights, one channel per statistic.
        xi: ``(C, K, K)`` target coefficients.
        tables: :func:`axis_tables` of the domain.
        lam_k: ``(K, K)`` metric weights :func:`metric_weights`.
        cos: the elementwise cosine (``jnp.cos`` or :func:`cos_poly`).
    Returns:
        ``(C,)``.
    """
    omega1, inv_h1, omega2, inv_h2 = tables
    C = w.shape[0]
    x1 = x[..., 0].reshape(-1)
    x2 = x[..., 1].reshape(-1)
    wp = w.reshape(C, -1)  # (C, P)
    fx = cos(omega1[:, None] * x1[None]) * inv_h1[:, None]  # (K, P)
    fy = cos(omega2[:, None] * x2[None]) * inv_h2[:, None]  # (K, P)
    a = wp[:, None, :] * fx[None]  # (C, K, P)
    raw = jnp.einsum("ckp,lp->ckl", a, fy)  # (C, K, K)
    total = wp.sum(-1)
    positive = total > 0
    inv = jnp.where(positive, 1.0 / jnp.where(positive, total, 1.0), 0.0)
    diff = raw * inv[:, None, None] - xi
    return (diff * lam_k * diff).sum(axis=(-2, -1))


def boundary_penalty(x: jax.Array, lengths: tuple[float, float],
                     agent_mask: jax.Array) -> jax.Array:
    """``sum_{real m, t, d} (x - clamp(x, 0, L))^2 / (M_r T)`` of one setup: a scalar.

    Args:
        x: ``(M, T, 2)`` positions.
        agent_mask: ``(M,)`` bool, padded agents excluded.
    """
    upper = jnp.asarray(lengths, dtype=x.dtype)
    d = x - jnp.minimum(jnp.maximum(x, 0.0), upper)
    mask = agent_mask.astype(x.dtype)
    scale = mask / (jnp.maximum(mask.sum(), 1.0) * x.shape[1])
    return ((d * d).sum(axis=(1, 2)) * scale).sum()


def relaxed_decisions(z: jax.Array, sensor_mask: jax.Array, agent_mask: jax.Array) -> jax.Array:
    """``lambda = softmax(z masked)[..., :N]``, one sensor at a time.

    The options of agent ``m`` are its onboard sensors (if ``m`` is real) and "none" (always
    open); closed options get logit ``-inf``, hence ``lambda = 0`` exactly.

    Args:
        z: ``(M, T, N + 1)`` logits, the last one for "none".
        sensor_mask: ``(M, N)`` bool; agent_mask: ``(M,)`` bool.
    Returns:
        ``(M, T, N)``.
    """
    opts = jnp.concatenate(
        [sensor_mask & agent_mask[:, None], jnp.ones_like(sensor_mask[:, :1])], axis=-1)
    masked = jnp.where(opts[:, None, :], z, -jnp.inf)
    return jax.nn.softmax(masked, axis=-1)[..., :-1]


def plain_loss(v, xi_combined, start, agent_mask, *, dt, u_max, lengths, boundary_weight,
               trig="xla"):
    """Plain ergodic objective of one setup: ``(loss, terms)``, scalars.

    ``Phi(c(1_real), xi') + boundary_weight B(x)`` (module docstring).

    Args:
        v: ``(M, T-1, 2)`` control parameters.
        xi_combined: ``(K, K)`` coefficients ``xi'`` of the combined map.
        start: ``(M, 2)``; agent_mask: ``(M,)`` bool.
        dt, u_max, lengths, boundary_weight: step length, control bound, ``(L1, L2)``, weight
            of the boundary term.
        trig: ``"xla"`` or ``"poly"`` (module docstring).
    """
    x = rollout(start, v, dt, u_max)
    K = xi_combined.shape[-1]
    dtype = x.dtype
    ones = jnp.broadcast_to(agent_mask.astype(dtype)[:, None], x.shape[:2])[None]  # (1, M, T)
    combined = pooled_metric(x, ones, xi_combined[None], axis_tables(K, lengths, dtype),
                             metric_weights(K, dtype), _cosine(trig))[0]
    boundary = boundary_penalty(x, lengths, agent_mask)
    loss = combined + boundary_weight * boundary
    return loss, {"combined": combined, "boundary": boundary}


def mosse_loss(v, z, xi, xi_combined, start, agent_mask, sensor_mask, targets, n_samples, *,
               dt, u_max, lengths, beta, budget_weight, boundary_weight, trig="xla"):
    """MO-SS-E objective ``J`` of one setup (module docstring): ``(loss, terms)``, scalars.

    Args:
        v: ``(M, T-1, 2)`` control parameters.
        z: ``(M, T, N + 1)`` sensing logits ("none" last).
        xi: ``(N, K, K)`` per-sensor map coefficients; xi_combined: ``(K, K)``.
        start: ``(M, 2)``; agent_mask: ``(M,)`` bool; sensor_mask: ``(M, N)`` bool.
        targets: ``(N,)`` per-sensor sample counts, or ``None`` for the team budget only.
        n_samples: scalar, the team's sample count ``n`` (used when ``targets`` is ``None``).
        dt, u_max, lengths: step length, control bound, ``(L1, L2)``.
        beta, budget_weight, boundary_weight: weights of the sparsity, budget and boundary terms.
        trig: ``"xla"`` or ``"poly"`` (module docstring).
    """
    x = rollout(start, v, dt, u_max)
    lam = relaxed_decisions(z, sensor_mask, agent_mask)  # (M, T, N)
    K = xi.shape[-1]
    dtype = x.dtype
    M, T = x.shape[:2]
    ones = jnp.broadcast_to(agent_mask.astype(dtype)[:, None], (M, T))[None]
    w = jnp.concatenate([jnp.moveaxis(lam, -1, 0), ones], axis=0)  # (N + 1, M, T)
    phi = pooled_metric(x, w, jnp.concatenate([xi, xi_combined[None]], axis=0),
                        axis_tables(K, lengths, dtype), metric_weights(K, dtype), _cosine(trig))
    coverage = phi[:-1].sum()
    combined = phi[-1]
    total = lam.sum()
    sparsity = total / (agent_mask.sum().astype(dtype) * T)
    if targets is None:
        budget = (total / n_samples.astype(dtype) - 1.0) ** 2
    else:
        q = targets.astype(dtype)
        used = (q > 0).astype(dtype)
        rel = (lam.sum(axis=(0, 1)) - q) / jnp.maximum(q, 1.0)
        budget = (rel * rel * used).sum() / jnp.maximum(used.sum(), 1.0)
    boundary = boundary_penalty(x, lengths, agent_mask)
    loss = (coverage + beta * sparsity + combined + budget_weight * budget
            + boundary_weight * boundary)
    terms = {"coverage": coverage, "sparsity": sparsity, "combined": combined, "budget": budget,
             "boundary": boundary, "relaxed_samples": total}
    return loss, terms


# --------------------------------------------------------------------------- Adam


def adam_schedule(iterations: int, lr: float, dtype) -> tuple[np.ndarray, np.ndarray]:
    """Per-step ``(lr / (1 - beta1^t), sqrt(1 - beta2^t))`` for ``t = 1 .. iterations``.

    Computed in float64 and rounded to ``dtype``, as torch computes the bias corrections in
    double precision. Returns two ``(iterations,)`` arrays.
    """
    t = np.arange(1, iterations + 1, dtype=np.float64)
    step_size = lr / (1.0 - BETA1**t)
    bc2_sqrt = np.sqrt(1.0 - BETA2**t)
    return step_size.astype(dtype), bc2_sqrt.astype(dtype)


def adam_update(p, g, m, s, step_size, bc2_sqrt):
    """One Adam step of ``torch.optim.Adam`` (no weight decay, no amsgrad).

    ``m <- m + (1 - beta1) (g - m)``, ``s <- beta2 s + (1 - beta2) g^2``,
    ``p <- p - step_size m / (sqrt(s) / bc2_sqrt + eps)`` with ``step_size = lr / (1 - beta1^t)``
    and ``bc2_sqrt = sqrt(1 - beta2^t)``, in torch's order of operations (its kernels' fused
    multiply-adds aside, so float32 results agree to rounding, not bit for bit). ``p, g, m, s``
    of one shape; ``step_size`` and ``bc2_sqrt`` scalars; returns the new ``(p, m, s)``.
    """
    m = m + (1.0 - BETA1) * (g - m)
    s = s * BETA2 + ((1.0 - BETA2) * g) * g
    p = p + (-step_size * m) / (jnp.sqrt(s) / bc2_sqrt + EPS)
    return p, m, s


# --------------------------------------------------------------------------- solvers


def _check_dtype(dtype) -> np.dtype:
    dtype = np.dtype(dtype)
    if dtype == np.float64 and not jax.config.jax_enable_x64:
        raise ValueError('float64 needs jax.config.update("jax_enable_x64", True) first')
    if dtype not in (np.float32, np.float64):
        raise ValueError(f"dtype must be float32 or float64, got {dtype}")
    return dtype


@functools.lru_cache(maxsize=32)
def make_plain_solver(*, iterations: int, lr: float = 0.05, dt: float, u_max: float,
                      lengths: tuple[float, float] = (1.0, 1.0), boundary_weight: float = 1e3,
                      trig: str = "xla"):
    """The jitted plain solver for these settings (built once per settings; compiled once per
    input shapes and dtype).

    The callable takes ``(xi_combined (S, K, K), starts (S, M, 2), agent_mask (S, M) bool,
    v0 (S, M, T-1, 2))`` as jax arrays (:func:`plain_args`) and returns a dict of jax arrays:
    ``positions (S, M, T, 2)``, ``v (S, M, T-1, 2)``, ``loss (S,)`` and ``terms`` (``combined``,
    ``boundary``, each ``(S,)``), all at the final iterate (after ``iterations`` Adam steps).
    ``trig``: the basis cosine, ``"xla"`` or ``"poly"`` (module docstring).
    """
    lengths = tuple(float(x) for x in lengths)
    _cosine(trig)
    loss_fn = functools.partial(plain_loss, dt=dt, u_max=u_max, lengths=lengths,
                                boundary_weight=boundary_weight, trig=trig)
    grad_fn = jax.vmap(jax.grad(lambda *a: loss_fn(*a)[0]))

    def solve(xi_combined, starts, agent_mask, v0):
        schedule = adam_schedule(iterations, lr, v0.dtype)

        def step(carry, sched):
            v, m, s = carry
            g = grad_fn(v, xi_combined, starts, agent_mask)
            return adam_update(v, g, m, s, *sched), None

        zeros = jnp.zeros_like(v0)
        (v, _, _), _ = lax.scan(step, (v0, zeros, zeros), schedule)
        loss, terms = jax.vmap(loss_fn)(v, xi_combined, starts, agent_mask)
        positions = jax.vmap(rollout, in_axes=(0, 0, None, None))(starts, v, dt, u_max)
        return {"positions": positions, "v": v, "loss": loss, "terms": terms}

    return jax.jit(solve)


@functools.lru_cache(maxsize=32)
def make_mosse_solver(*, iterations: int, lr: float = 0.05, lr_sensing: float = 0.1, dt: float,
                      u_max: float, lengths: tuple[float, float] = (1.0, 1.0), beta: float = 1e-3,
                      budget_weight: float = 10.0, boundary_weight: float = 1e3,
                      trig: str = "xla"):
    """The jitted MO-SS-E solver for these settings (built once per settings; compiled once per
    input shapes, dtype and whether ``targets`` is given).

    The callable takes ``(xi (S, N, K, K), xi_combined (S, K, K), starts (S, M, 2),
    agent_mask (S, M) bool, sensor_mask (S, M, N) bool, v0 (S, M, T-1, 2),
    z0 (S, M, T, N + 1), targets (S, N) or None, n_samples (S,))`` as jax arrays
    (:func:`mosse_args`) and returns a dict of jax arrays at the final iterate:
    ``positions (S, M, T, 2)``, ``lam (S, M, T, N)``, ``v``, ``z``, ``loss (S,)`` and ``terms``
    (``coverage``, ``sparsity``, ``combined``, ``budget``, ``boundary``, ``relaxed_samples``,
    each ``(S,)``). ``v`` is stepped with ``lr`` and ``z`` with ``lr_sensing``; ``trig`` as in
    :func:`make_plain_solver`.
    """
    lengths = tuple(float(x) for x in lengths)
    _cosine(trig)
    loss_fn = functools.partial(mosse_loss, dt=dt, u_max=u_max, lengths=lengths, beta=beta,
                                budget_weight=budget_weight, boundary_weight=boundary_weight,
                                trig=trig)

    def solve(xi, xi_combined, starts, agent_mask, sensor_mask, v0, z0, targets, n_samples):
        size_v, bc2 = adam_schedule(iterations, lr, v0.dtype)
        size_z, _ = adam_schedule(iterations, lr_sensing, v0.dtype)
        fixed = (xi, xi_combined, starts, agent_mask, sensor_mask, targets, n_samples)
        in_axes = (0, 0, 0, 0, 0, 0, 0, None if targets is None else 0, 0)
        grads = jax.vmap(jax.grad(lambda *a: loss_fn(*a)[0], argnums=(0, 1)), in_axes=in_axes)

        def step(carry, sched):
            (v, mv, sv), (z, mz, sz) = carry
            sv_t, sz_t, bc2_t = sched
            gv, gz = grads(v, z, *fixed)
            return (adam_update(v, gv, mv, sv, sv_t, bc2_t),
                    adam_update(z, gz, mz, sz, sz_t, bc2_t)), None

        init = ((v0, jnp.zeros_like(v0), jnp.zeros_like(v0)),
                (z0, jnp.zeros_like(z0), jnp.zeros_like(z0)))
        ((v, _, _), (z, _, _)), _ = lax.scan(step, init, (size_v, size_z, bc2))
        loss, terms = jax.vmap(loss_fn, in_axes=in_axes)(v, z, *fixed)
        positions = jax.vmap(rollout, in_axes=(0, 0, None, None))(starts, v, dt, u_max)
        lam = jax.vmap(relaxed_decisions)(z, sensor_mask, agent_mask)
        return {"positions": positions, "lam": lam, "v": v, "z": z, "loss": loss,
                "terms": terms}

    return jax.jit(solve)


def plain_args(xi_combined, starts, agent_mask, v0, dtype=np.float32) -> tuple[jax.Array, ...]:
    """The plain solver's inputs as jax arrays (floats in ``dtype``, the mask as bool).

    Args:
        xi_combined: ``(S, K, K)``; starts: ``(S, M, 2)``; agent_mask: ``(S, M)`` bool;
        v0: ``(S, M, T-1, 2)``.
    """
    dtype = _check_dtype(dtype)
    return (jnp.asarray(xi_combined, dtype), jnp.asarray(starts, dtype),
            jnp.asarray(agent_mask, bool), jnp.asarray(v0, dtype))


def mosse_args(xi, xi_combined, starts, agent_mask, sensor_mask, v0, z0, targets, n_samples,
               dtype=np.float32) -> tuple:
    """The MO-SS-E solver's inputs as jax arrays (floats in ``dtype``, masks as bool).

    Args:
        xi: ``(S, N, K, K)``; xi_combined: ``(S, K, K)``; starts: ``(S, M, 2)``;
        agent_mask: ``(S, M)`` bool; sensor_mask: ``(S, M, N)`` bool; v0: ``(S, M, T-1, 2)``;
        z0: ``(S, M, T, N + 1)``; targets: ``(S, N)`` counts or ``None``; n_samples: ``(S,)``.
    """
    dtype = _check_dtype(dtype)
    return (jnp.asarray(xi, dtype), jnp.asarray(xi_combined, dtype), jnp.asarray(starts, dtype),
            jnp.asarray(agent_mask, bool), jnp.asarray(sensor_mask, bool),
            jnp.asarray(v0, dtype), jnp.asarray(z0, dtype),
            None if targets is None else jnp.asarray(targets, dtype),
            jnp.asarray(n_samples, dtype))


def _to_numpy(tree) -> dict:
    return jax.tree_util.tree_map(np.asarray, jax.block_until_ready(tree))


def plain_solve(xi_combined, starts, agent_mask, v0, *, iterations: int, lr: float = 0.05,
                dt: float, u_max: float, lengths=(1.0, 1.0), boundary_weight: float = 1e3,
                dtype=np.float32, trig: str = "xla") -> dict:
    """Plain ergodic trajectories of a batch of setups (module docstring), numpy in and out.

    The first call for a shape compiles (see :func:`make_plain_solver`).

    Args:
        xi_combined: ``(S, K, K)`` coefficients ``xi'`` of the combined maps.
        starts: ``(S, M, 2)`` start positions.
        agent_mask: ``(S, M)`` bool, real agents.
        v0: ``(S, M, T-1, 2)`` initial control parameters.
        iterations, lr: Adam steps and learning rate.
        dt, u_max, lengths, boundary_weight: as in :func:`plain_loss`.
        dtype: float32 or float64; trig: ``"xla"`` or ``"poly"`` (module docstring).
    Returns:
        dict of numpy arrays: ``positions (S, M, T, 2)``, ``loss (S,)`` (the objective at the
        final iterate), ``v (S, M, T-1, 2)`` and ``terms`` (dict of ``(S,)``).
    """
    solver = make_plain_solver(iterations=int(iterations), lr=float(lr), dt=float(dt),
                               u_max=float(u_max), lengths=tuple(float(x) for x in lengths),
                               boundary_weight=float(boundary_weight), trig=trig)
    return _to_numpy(solver(*plain_args(xi_combined, starts, agent_mask, v0, dtype)))


def mosse_solve(xi, xi_combined, starts, agent_mask, sensor_mask, v0, z0, targets, n_samples, *,
                iterations: int, lr: float = 0.05, lr_sensing: float = 0.1, dt: float,
                u_max: float, lengths=(1.0, 1.0), beta: float = 1e-3,
                budget_weight: float = 10.0, boundary_weight: float = 1e3,
                dtype=np.float32, trig: str = "xla") -> dict:
    """Joint trajectories and relaxed sensing decisions minimising ``J`` (module docstring),
    numpy in and out. The first call for a shape compiles (see :func:`make_mosse_solver`).

    Args:
        xi: ``(S, N, K, K)`` per-sensor map coefficients.
        xi_combined: ``(S, K, K)`` combined-map coefficients.
        starts: ``(S, M, 2)``; agent_mask: ``(S, M)`` bool; sensor_mask: ``(S, M, N)`` bool.
        v0: ``(S, M, T-1, 2)`` initial control parameters.
        z0: ``(S, M, T, N + 1)`` initial sensing logits ("none" last).
        targets: ``(S, N)`` per-sensor sample counts, or ``None`` for the team count only.
        n_samples: ``(S,)`` the team's sample count ``n``.
        iterations, lr, lr_sensing: Adam steps and the learning rates of ``v`` and ``z``.
        dt, u_max, lengths, beta, budget_weight, boundary_weight: as in :func:`mosse_loss`.
        dtype: float32 or float64; trig: ``"xla"`` or ``"poly"`` (module docstring).
    Returns:
        dict of numpy arrays: ``positions (S, M, T, 2)``, ``lam (S, M, T, N)``, ``loss (S,)``,
        ``v``, ``z`` and ``terms`` (dict of ``(S,)``), at the final iterate.
    """
    solver = make_mosse_solver(
        iterations=int(iterations), lr=float(lr), lr_sensing=float(lr_sensing), dt=float(dt),
        u_max=float(u_max), lengths=tuple(float(x) for x in lengths), beta=float(beta),
        budget_weight=float(budget_weight), boundary_weight=float(boundary_weight), trig=trig)
    args = mosse_args(xi, xi_combined, starts, agent_mask, sensor_mask, v0, z0, targets,
                      n_samples, dtype)
    return _to_numpy(solver(*args))
