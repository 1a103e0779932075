"""A compiled optimiser step: forward, backward, Adam and the divergence guard in one graph.

At small batches an eager iteration of :class:`~ergosense.core.solver.Solver` is mostly fixed
work (operator dispatch, autograd bookkeeping, Python), whatever the batch holds. This
module writes one iteration as a pure function of plain tensors and hands it to
``torch.compile``, which turns it into a handful of fused C++ loops and three batched matrix
products, and runs all the iterations of a solve inside one compiled ``while_loop``: no host
work between iterations (measurements: ``benchmarks/compile_step.py``, ``benchmarks/README.md``).

The iteration is the engine's (:func:`~ergosense.core.optimise.optimise_plain`,
:func:`~ergosense.core.optimise.optimise_mosse`), with the same numbers to rounding. Per setup
``s``, with the parameters packed into one row ``theta_s`` (``_Layout``):

1. loss and gradient of the objective at ``theta_s`` (below), ``L_s`` and ``g_s``;
2. the divergence guard: ``bad_s = !finite(L_s) or !finite(g_s)``; a setup turning bad for the
   first time is restored to its last finite iterate ``h_s`` and frozen (``diverged``); a
   frozen setup's gradient is zero, its held iterate is not updated;
3. optional :class:`~ergosense.core.solver.Plateau` rules (stopping), evaluated on ``L_s``;
4. Adam (torch's formula): with ``t = it + 1``,
   ``m = b1 m + (1 - b1) g``, ``v = b2 v + (1 - b2) g^2``,
   ``theta -= (lr / (1 - b1^t)) m / (sqrt(v) / sqrt(1 - b2^t) + eps)``, ``lr`` per parameter;
5. frozen setups are put back to ``h_s``.

Every branch of the eager solver is a ``torch.where`` mask here: nothing waits on the host. The
iteration count is a 0-d tensor, so the graph does not change from one iteration to the next.

The objective's gradient: the ergodic metric of every weight channel ``c`` (the ``N`` sensors'
decisions and the plain trajectory) and its hand-derived backward, written for the compiler
(:func:`_metric_value_and_grad`); everything else (dynamics rollout, relaxed decisions, budget,
sparsity, boundary, control effort, decision entropy) is plain tensor code differentiated with
``torch.func.vjp`` inside the same graph. The dynamics are the problem's own
(``problem.dynamics.rollout``), so any dynamics written in plain tensor operations compile.

Entry points:

- :func:`solve` -- a drop-in for ``Solver.solve`` (what the optimisers call), returning the same
  :class:`~ergosense.core.solver.SolverResult`; falls back to the eager solver where the compiled
  path does not apply (:func:`unsupported`) or compiling fails;
- :func:`optimise_plain_compiled`, :func:`optimise_mosse_compiled` -- the engine's optimisers on
  one team size, through :func:`solve`;
- :class:`CompiledStep` -- the step itself (``init`` / ``run`` / ``params``), for benchmarks.

Shapes are static per compiled graph (``dynamic=False``): one compile per
``(setups, agents, T, N, K)`` and settings, reused for every later solve of that shape in
the process; the batch can be padded up to a bucket (:func:`bucket_size`) so that nearby batch
sizes share one graph. torch caches the generated C++ on disk (``TORCHINDUCTOR_CACHE_DIR``),
which shortens a later process's compile; the whole-graph cache does not take ``while_loop``
graphs in torch 2.13 (``CompileOptions(loop=False)``: one call per iteration, slower steps, a
shorter cached compile). Compile times and speed-ups: ``benchmarks/README.md``.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

from .basis import axis_tables, inverse_totals, metric_weights_tensor
from .dynamics import SingleIntegrator
from .problem import Problem
from .sensing import option_mask
from .solver import (
    COMPILE_MODES,
    Plateau,
    Solver,
    SolverResult,
    SolverSettings,
    SolverState,
    compile_mode,
)

MAX_ITERATIONS = 1 << 16  # the length of the bias-correction tables (longer runs: eager)
KINDS = ("plain", "mosse")
BETA1, BETA2, ADAM_EPS = 0.9, 0.999, 1e-8

# ``auto``: compile a solve whose estimated eager time would pay for the compile within it. With
# a compile of ``C`` seconds and a compiled step ``s`` times faster, a solve of ``E`` eager seconds
# gains once ``E > C s / (s - 1)``; the constants below are measured (``benchmarks/README.md``,
# ``benchmarks/compile_step.py``: cold compile ~25 s, large-batch speed-up ~2.4x, eager cost per
# iteration = fixed + per agent-step), and 40 s covers the cold compile at the large-batch speed.
AUTO_COMPILE_SECONDS = 40.0
EAGER_FIXED_SECONDS = 1.2e-3
EAGER_POINT_SECONDS = 0.3e-6

# the objective settings the compiled step implements; any other field must keep its default
_OBJECTIVE_FIELDS = {"beta", "budget_weight", "boundary_weight", "control_weight", "binarise",
                     "normalisation"}
# solver settings the compiled solve honours (the others only shape the batches before it)
_SOLVER_FIELDS = {"iterations", "lr", "lr_sensing", "init_scale", "logit_noise", "temperature",
                  "seed", "log_every", "chunk_points", "grouped", "pack_points", "stop_patience",
                  "stop_tolerance", "objective", "compile"}
# problem fields the compiled step reads (a new field with a non-default value falls back)
_PROBLEM_FIELDS = {"basis", "xi", "xi_combined", "densities", "start_states", "sensor_mask",
                   "agent_mask", "budget", "n_samples", "seeds", "combine_weights", "T", "dt",
                   "u_max", "dynamics", "objective_names", "one_sensor_at_a_time", "past"}


@dataclass(frozen=True)
class CompileOptions:
    """How the step is compiled.

    Attributes:
        loop: run all the iterations of a solve in one compiled call, a
            ``torch._higher_order_ops.while_loop`` whose body is one iteration (default; no
            per-iteration host work; the solve is cut into segments only where callbacks or
            ``log_every`` need per-iteration records).
        chunk: without ``loop``: iterations per compiled call (an unrolled loop; the compile
            grows with it). A run of ``n`` iterations makes ``ceil(n / chunk)`` calls; the last
            call's surplus iterations are masked out (no recompile).
        mode: ``torch.compile`` mode (``None``: default; ``"max-autotune-no-cudagraphs"``).
        dynamic: ``torch.compile(dynamic=...)``; ``False`` (static shapes, the fastest code);
            ``True`` implies ``loop=False`` (torch 2.13 cannot lower a dynamic ``while_loop``).
        cpp_wrapper: generate the graph's host code in C++ instead of Python (less per-kernel
            overhead; slower first compile).
        bucket: pad the batch up to :func:`bucket_size` so that nearby batch sizes share one
            compiled graph (padded rows are copies of the first setup, dropped at the end).
    """

    loop: bool = True
    chunk: int = 1
    mode: str | None = None
    dynamic: bool | None = False
    cpp_wrapper: bool = True
    bucket: bool = False

    def __post_init__(self):
        if not isinstance(self.chunk, int) or self.chunk < 1:
            raise ValueError(f"chunk must be an int >= 1, got {self.chunk!r}")


def bucket_size(n: int) -> int:
    """The padded batch size of ``n`` setups: ``n`` itself up to 4, then the next of
    ``4, 8, 16, 25, 32, 50, 64, 100, 128, 200, 256`` and multiples of 100."""
    for b in (1, 2, 3, 4, 8, 16, 25, 32, 50, 64, 100, 128, 200, 256):
        if n <= b:
            return b
    return int(math.ceil(n / 100) * 100)


# ---------------------------------------------------------------------------------- static spec
@dataclass(frozen=True)
class _Spec:
    """Everything a compiled graph bakes in as a constant (its cache key, with the shapes)."""

    kind: str
    S: int
    M: int
    T: int
    N: int
    K: int
    C_ctrl: int
    dtype: torch.dtype
    lengths: tuple[float, float]
    dt: float
    temperature: float
    exclusive: bool
    pooled: bool
    has_past: bool
    has_targets: bool
    beta: float
    budget_weight: float
    boundary_weight: float
    control_weight: float
    binarise: float
    plateaus: tuple[tuple[int, float], ...]
    chunk: int

    @property
    def P(self) -> int:
        return self.M * self.T

    @property
    def Dv(self) -> int:
        return self.C_ctrl * self.M * (self.T - 1)

    @property
    def Dz(self) -> int:
        return (self.N + 1) * self.M * self.T if self.kind == "mosse" else 0

    @property
    def channels(self) -> int:
        return self.N + 1 if self.kind == "mosse" else 1


class _Data(NamedTuple):
    """The problem's tensors a step reads (graph inputs, not constants).

    Shapes: ``start`` ``(S, M, D)``; ``mask`` ``(S, M)`` real agents (float); ``opts``
    ``(S, N + 1, M, 1)`` open options (bool); ``onboard`` ``(S, N, M, 1)`` (float); ``xi``
    ``(S, C, K, K)`` channel targets; ``n`` ``(S,)`` sample counts; ``targets`` ``(S, N)``;
    ``past_raw`` ``(S, C, K, K)``, ``past_totals`` ``(S, C)``; ``Lambda`` ``(K, K)``; ``tables``
    ``(omega1, inv_h1, omega2, inv_h2)`` each ``(K,)``; ``lr`` ``(D,)`` float64; ``ramp_steps``
    0-d; ``bias1``, ``bias2_sqrt`` ``(MAX_ITERATIONS,)`` float64 Adam bias corrections
    ``1 - b1^t`` and ``sqrt(1 - b2^t)`` at ``t = it + 1`` (a table: the compiler would otherwise
    evaluate the powers once per element).
    """

    start: torch.Tensor
    mask: torch.Tensor
    opts: torch.Tensor
    onboard: torch.Tensor
    xi: torch.Tensor
    n: torch.Tensor
    targets: torch.Tensor
    past_raw: torch.Tensor
    past_totals: torch.Tensor
    Lambda: torch.Tensor
    tables: tuple
    lr: torch.Tensor
    ramp_steps: torch.Tensor
    bias1: torch.Tensor
    bias2_sqrt: torch.Tensor


class _State(NamedTuple):
    """The optimiser state, all rows per setup: ``theta``, ``m``, ``v2``, ``held`` ``(S, D)``;
    ``diverged``, ``stopped`` ``(S,)`` bool; ``diverged_at``, ``stopped_at`` ``(S,)`` int64;
    ``best`` ``(R, S)``, ``since`` ``(R, S)`` int64 for ``R`` Plateau rules; ``it`` 0-d float64
    (iterations taken); ``loss`` ``(S,)`` the loss of the iterate the last iteration started from
    (the eager solver's ``state.loss``)."""

    theta: torch.Tensor
    m: torch.Tensor
    v2: torch.Tensor
    held: torch.Tensor
    diverged: torch.Tensor
    stopped: torch.Tensor
    diverged_at: torch.Tensor
    stopped_at: torch.Tensor
    best: torch.Tensor
    since: torch.Tensor
    it: torch.Tensor
    loss: torch.Tensor


# ------------------------------------------------------------------------------ the objective
def _metric_value_and_grad(X, w, xi, Lambda, tables, pool, past_raw, past_totals, need_w: bool):
    """The ergodic metric of every channel and its gradient (SPEC 2; ``metric.py``'s fused
    metric, laid out for the compiler).

    With ``f_k(x) = cos(omega_k x_1) / h_{1,k}``, ``g_l(x) = cos(omega_l x_2) / h_{2,l}``:

        R[c, k, l] = sum_p w[c, p] f_k(x_p) g_l(x_p)        (one batched product, ``a fy^T``)
        Z_c = sum_p w[c, p] (+ past totals; summed over a group when pooled)
        c = (R + past raw) / Z_c,   Phi_c = sum_kl Lambda (c - xi)^2,

    and, for ``D = 2 Lambda (c - xi)`` and ``G = D / Z``:

        dPhi/dw[c, p]  = sum_kl G f_k g_l - sum_kl D c / Z_c     (the second: through Z;
                                                             summed over c's group if pooled),
        dPhi/dx_1[p]   = -sum_k (sum_c w[c, p] (G g)[c, k, p]) sin(omega_k x_1) omega_k / h_{1,k},
        dPhi/dx_2[p]   = -sum_l (sum_c w[c, p] (G^T f)[c, l, p]) sin(omega_l x_2) omega_l / h_{2,l},

    ``G g`` and ``G^T f`` being the other two batched products. Both cosine tables are inputs of a
    matrix product, which keeps the compiler from recomputing them inside the ``(S, C, K, P)``
    loops.

    Args:
        X: ``(S, 2, P)`` positions, coordinate-major.
        w: ``(S, C, P)`` channel weights.
        xi: ``(S, C, K, K)``.
        pool: ``(C, C)`` channels sharing a normaliser, or ``None``.
        past_raw, past_totals: ``(S, C, K, K)`` / ``(S, C)`` executed sums, or ``None``.
    Returns:
        ``phi (S, C)``, ``dPhi/dX (S, 2, P)`` (summed over channels), ``dPhi/dw (S, C, P)`` or
        ``None``.
    """
    S, C, P = w.shape
    om1, ih1, om2, ih2 = tables
    K = om1.shape[0]
    th1 = X[:, 0, None, :] * om1[:, None]
    th2 = X[:, 1, None, :] * om2[:, None]
    fx = torch.cos(th1) * ih1[:, None]  # (S, K, P)
    fy = torch.cos(th2) * ih2[:, None]
    a = (w[:, :, None, :] * fx[:, None]).reshape(S, C * K, P)
    raw = torch.bmm(a, fy.transpose(1, 2)).view(S, C, K, K)
    if past_raw is None and pool is None:
        inv = inverse_totals(w)
    else:
        totals = w.sum(-1)
        if past_raw is not None:
            raw = raw + past_raw
            totals = totals + past_totals
        if pool is not None:
            totals = totals @ pool
        inv = inverse_totals(totals.unsqueeze(-1))
    c = raw * inv[..., None, None]
    diff = c - xi
    weighted = diff * Lambda
    phi = (weighted * diff).sum(dim=(-2, -1))
    dc = 2.0 * weighted
    G = dc * inv[..., None, None]  # dPhi/dR
    z_fy = torch.bmm(G.view(S, C * K, K), fy).view(S, C, K, P)
    z_fx = torch.bmm(G.transpose(2, 3).reshape(S, C * K, K), fx).view(S, C, K, P)
    gfx = (z_fy * w[:, :, None]).sum(1)  # (S, K, P)
    gfy = (z_fx * w[:, :, None]).sum(1)
    gx1 = -(gfx * torch.sin(th1) * (om1 * ih1)[:, None]).sum(1)
    gx2 = -(gfy * torch.sin(th2) * (om2 * ih2)[:, None]).sum(1)
    gX = torch.stack([gx1, gx2], 1)
    gw = None
    if need_w:
        through = (dc * c).sum(dim=(-2, -1)) * inv
        if pool is not None:
            through = through @ pool
        gw = (z_fy * fx[:, None]).sum(2) - through.unsqueeze(-1)
    return phi, gX, gw


def _terms(spec: _Spec, dynamics, data: _Data, x, u, z, ramp):
    """Every term of the loss but the metric, from coordinate-major tensors.

    Args:
        x: ``(S, 2, M, T)`` positions; ``u``: ``(S, C, M, T-1)`` controls (``None`` unless the
            control term is weighted); ``z``: ``(S, N + 1, M, T)`` sensing logits (MO-SS-E).
    Returns:
        ``(lam (S, N, P) or None, loss (S,))``: the relaxed decisions (the metric's sensor
        channels) and ``boundary_weight * boundary + control_weight * control`` (plain), plus
        ``beta * sparsity + budget_weight * budget + ramp * entropy`` (MO-SS-E), as in
        :func:`~ergosense.core.objective.mosse_objective`.
    """
    S, M, T, N = spec.S, spec.M, spec.T, spec.N
    mask = data.mask  # (S, M) float
    team = mask.sum(-1)
    team1 = team.clamp_min(1)
    # boundary: sum_{m real, t, d} (x - clamp(x, 0, L))^2 / (M_real T)
    upper = torch.tensor(spec.lengths, dtype=x.dtype)[None, :, None, None]
    d = x - torch.minimum(x.clamp_min(0), upper)
    scale = mask / (team1[:, None] * T)
    loss = spec.boundary_weight * ((d * d).sum(dim=(1, 3)) * scale).sum(-1)
    if spec.control_weight:
        u2 = dynamics.effort(u.permute(0, 2, 3, 1)) * mask[..., None]
        loss = loss + spec.control_weight * u2.sum(dim=(1, 2)) / (team1 * (T - 1))
    if spec.kind == "plain":
        return None, loss
    if spec.temperature != 1.0:
        z = z / spec.temperature
    if spec.exclusive:
        lam = torch.softmax(torch.where(data.opts, z, -math.inf), dim=1)[:, :N]
    else:
        lam = torch.sigmoid(z[:, :N]) * data.onboard  # (S, N, M, T)
    total = lam.sum(dim=(1, 2, 3))
    loss = loss + spec.beta * total / (team * T)
    if spec.has_targets:
        q = data.targets
        used = q > 0
        rel = (lam.sum(dim=(2, 3)) - q) / q.clamp_min(1)
        budget = (rel * rel * used).sum(-1) / used.sum(-1).clamp_min(1)
    else:
        n = data.n
        budget = torch.where(n > 0, (total / n.clamp_min(1) - 1.0) ** 2, total * total)
    loss = loss + spec.budget_weight * budget
    if spec.binarise:
        loss = loss + ramp * _entropy(lam, mask, team1, spec.exclusive)
    return lam.reshape(S, N, M * T), loss


def _objective(spec: _Spec, dynamics, theta, data: _Data, ramp):
    """Loss ``(S,)`` and its gradient ``(S, D)`` at ``theta`` (module docstring).

    The single integrator (the default dynamics) is rolled out and differentiated by hand in
    the coordinate-major layout (:func:`_single_integrator`); any other dynamics goes through
    ``torch.func.vjp`` of its own ``rollout``.
    """
    S, M, T, N = spec.S, spec.M, spec.T, spec.N
    P = spec.P
    mosse = spec.kind == "mosse"
    z = theta[:, spec.Dv:].view(S, N + 1, M, T) if mosse else None
    single = _is_single_integrator(dynamics)
    if single:
        v = theta[:, :spec.Dv].view(S, spec.C_ctrl, M, T - 1)
        x, u, backward = _single_integrator(v, data.start, dynamics.u_max, spec.dt)
        names = ["x"] + (["u"] if spec.control_weight else []) + (["z"] if mosse else [])
        given = {"x": x, "u": u, "z": z}

        def rest(*a):
            t = dict(zip(names, a, strict=True))
            return _drop_none(_terms(spec, dynamics, data, t["x"], t.get("u"), t.get("z"), ramp))

        outs, back = torch.func.vjp(rest, *(given[n] for n in names))
    else:
        def rest(theta):
            v = theta[:, :spec.Dv].view(S, spec.C_ctrl, M, T - 1).permute(0, 2, 3, 1)
            x = dynamics.rollout(data.start, v, spec.dt)[..., :2].permute(0, 3, 1, 2)
            u = dynamics.controls(v).permute(0, 3, 1, 2) if spec.control_weight else None
            zz = theta[:, spec.Dv:].view(S, N + 1, M, T) if mosse else None
            return (x.reshape(S, 2, P),) + _drop_none(_terms(spec, dynamics, data, x, u, zz, ramp))

        (X, *outs), back = torch.func.vjp(rest, theta)
        x = X.view(S, 2, M, T)
    lam, other = outs if mosse else (None, outs[0])
    ones = data.mask[:, None, :, None].expand(S, 1, M, T).reshape(S, 1, P)
    w = torch.cat([lam, ones], 1) if mosse else ones
    pool = None
    if spec.pooled and mosse:
        g = torch.tensor([0] * N + [1])
        pool = (g[:, None] == g[None, :]).to(theta.dtype)
    past_raw = data.past_raw if spec.has_past else None
    past_totals = data.past_totals if spec.has_past else None
    phi, gX, gw = _metric_value_and_grad(x.reshape(S, 2, P), w, data.xi, data.Lambda,
                                         data.tables, pool, past_raw, past_totals, mosse)
    loss = phi.sum(-1) + other
    ones_s = torch.ones_like(other)
    cot = (gw[:, :N], ones_s) if mosse else (ones_s,)
    if not single:
        (grad,) = back((gX, *cot))
        return loss, grad
    grads = dict(zip(names, back(cot), strict=True))
    gv = backward(grads["x"] + gX.view(S, 2, M, T), grads.get("u")).reshape(S, -1)
    return loss, (torch.cat([gv, grads["z"].reshape(S, -1)], 1) if mosse else gv)


def _drop_none(t: tuple) -> tuple:
    return tuple(a for a in t if a is not None)


def _is_single_integrator(dynamics) -> bool:
    return type(dynamics) is SingleIntegrator and dynamics.control_dim == 2


def _single_integrator(v, start, u_max: float, dt: float):
    """The single integrator of :mod:`~ergosense.core.dynamics`, coordinate-major.

    ``u = u_max v / sqrt(1 + |v|^2)``, ``x_t = x_0 + dt sum_{tau < t} u_tau``; with
    ``s = u_max (1 + |v|^2)^{-1/2}`` the backward is

        dL/du_tau = dt sum_{t > tau} dL/dx_t (+ the control term's dL/du),
        dL/dv = s dL/du - (s / (1 + |v|^2)) v (v . dL/du).

    Args:
        v: ``(S, 2, M, T-1)``; start: ``(S, M, D)`` start states.
    Returns:
        ``x (S, 2, M, T)``, ``u (S, 2, M, T-1)`` and ``backward(dL/dx, dL/du or None) -> dL/dv``.
    """
    sq = v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1]  # (S, M, T-1)
    r2 = 1.0 / (1.0 + sq)
    s = u_max * torch.rsqrt(1.0 + sq)
    u = v * s[:, None]
    x0 = start[..., :2].permute(0, 2, 1).unsqueeze(-1)  # (S, 2, M, 1)
    # x_0 + cumsum of the steps with a zero step first: the engine's numbers (0 + a = a), laid
    # out like the steps (coordinate-major) rather than like the start states
    x = x0 + torch.cumsum(torch.nn.functional.pad(u * dt, (1, 0)), -1)

    def backward(gx, gu):
        g = torch.flip(torch.cumsum(torch.flip(gx[..., 1:], (-1,)), -1), (-1,)) * dt
        if gu is not None:
            g = g + gu
        dot = v[:, 0] * g[:, 0] + v[:, 1] * g[:, 1]
        return s[:, None] * g - (s * r2 * dot)[:, None] * v

    return x, u, backward


def _entropy(lam, mask, team1, exclusive: bool):
    """:func:`~ergosense.core.objective.decision_entropy` of channels-first ``lam``
    ``(S, N, M, T)``: mean entropy per real agent-step, ``(S,)``."""
    eps = 1e-12
    if exclusive:
        none = (1 - lam.sum(1)).clamp_min(0)
        h = -(lam * torch.log(lam + eps)).sum(1) - none * torch.log(none + eps)
    else:
        h = -(lam * torch.log(lam + eps) + (1 - lam) * torch.log(1 - lam + eps)).sum(1)
    h = h * mask[..., None]
    return h.sum(dim=(1, 2)) / (team1 * lam.shape[-1])


# ------------------------------------------------------------------------------- one iteration
def _iteration(spec: _Spec, dynamics, state: _State, data: _Data, active, objective=None):
    """One solver iteration (module docstring, steps 1-5); ``active`` (0-d bool) masks the
    whole update out (the surplus iterations of a run's last chunk). ``objective`` replaces
    :func:`_objective` (same signature; for measuring other formulations)."""
    it = state.it
    dtype = state.theta.dtype
    ramp = None
    if spec.binarise:
        ramp = (spec.binarise * torch.clamp(it / data.ramp_steps, max=1.0)).to(dtype)
    loss, grad = (objective or _objective)(spec, dynamics, state.theta, data, ramp)
    # divergence guard: first non-finite loss or gradient -> back to the last finite iterate
    # (sum_j 0 * g_j is NaN exactly when some g_j is not finite: one vectorised reduction)
    bad = ~torch.isfinite(loss) | ~torch.isfinite((grad * 0.0).sum(1))
    newly = bad & ~(state.diverged | state.stopped)
    diverged = state.diverged | newly
    it_long = it.to(torch.int64)
    diverged_at = torch.where(newly, it_long, state.diverged_at)
    theta = torch.where(newly[:, None], state.held, state.theta)
    # stopping rules (Plateau), on the loss of this iterate
    stopped, stopped_at = state.stopped, state.stopped_at
    best, since = state.best, state.since
    if spec.plateaus:
        bests, sinces = [], []
        for r, (patience, tolerance) in enumerate(spec.plateaus):
            b, s = best[r], since[r]
            finite = torch.isfinite(loss)
            improved = finite & (b - loss > tolerance * b.abs().nan_to_num(0))
            improved = improved | (finite & ~torch.isfinite(b))
            b = torch.where(improved, loss, b)
            s = torch.where(improved, 0, s + 1)
            stop = (s >= patience) & ~(diverged | stopped)
            stopped = stopped | stop
            stopped_at = torch.where(stop, it_long, stopped_at)
            bests.append(b)
            sinces.append(s)
        best, since = torch.stack(bests), torch.stack(sinces)
    frozen = (diverged | stopped)[:, None]
    grad = torch.where(frozen, 0.0, grad)
    held = torch.where(diverged[:, None], state.held, theta)
    # Adam, torch's formula (bias corrections in float64, as torch computes its step scalars)
    at = it_long.reshape(1)
    bc1 = data.bias1.index_select(0, at).reshape(())
    bc2_sqrt = data.bias2_sqrt.index_select(0, at).reshape(())
    m = state.m * BETA1 + grad * (1 - BETA1)
    v2 = state.v2 * BETA2 + (1 - BETA2) * grad * grad
    denom = torch.sqrt(v2) / bc2_sqrt.to(dtype) + ADAM_EPS
    new = theta - (data.lr / bc1).to(dtype) * m / denom
    new = torch.where(frozen, held, new)
    out = _State(new, m, v2, held, diverged, stopped, diverged_at, stopped_at, best, since,
                 it + 1, loss)
    if active is not None:
        out = _State(*(torch.where(active, a, b) for a, b in zip(out, state, strict=True)))
    return out


def _frozen_all(state: _State):
    return (state.diverged | state.stopped).all()


def _chunk_fn(spec: _Spec, dynamics, objective=None):
    """``(state, data, limit) -> state``: ``spec.chunk`` iterations unrolled, each masked out
    once ``it >= limit`` or every setup is frozen (where the eager solver stops)."""

    def run(state: _State, data: _Data, limit):
        for _ in range(spec.chunk):
            active = (state.it < limit) & ~_frozen_all(state)
            state = _iteration(spec, dynamics, state, data, active, objective)
        return state

    return run


def _loop_fn(spec: _Spec, dynamics, objective=None):
    """``(state, data, limit) -> state``: iterations until ``it == limit`` or every setup is
    frozen, as one compiled ``while_loop`` (its body is one iteration; no host work between
    iterations)."""
    from torch._higher_order_ops.while_loop import while_loop

    def run(state: _State, data: _Data, limit):
        def cond(*carry):
            st = _State(*carry)
            return (st.it < limit) & ~_frozen_all(st)

        def body(*carry):
            out = _iteration(spec, dynamics, _State(*carry), data, None, objective)
            # a loop body may not return its inputs unchanged: copy those (e.g. unused rules)
            return tuple(o.clone() if o is c else o for o, c in zip(out, carry, strict=True))

        return _State(*while_loop(cond, body, tuple(state)))

    return run


def _loop_available() -> bool:
    try:
        from torch._higher_order_ops.while_loop import while_loop  # noqa: F401
    except ImportError:
        return False
    return True


# -------------------------------------------------------------------------------- the layout
@dataclass(frozen=True)
class _Layout:
    """Parameters <-> the packed row ``theta`` ``(S, D)``.

    ``v`` ``(S, M, T-1, C)`` is stored coordinate-major, ``(S, C, M, T-1)`` flattened, so that the
    rollout and the metric read each coordinate contiguously; the sensing logits are the
    engine's channels-first leaf ``(S, N + 1, M, T)`` flattened. Adam is element-wise, so the
    layout changes no value.
    """

    spec: _Spec

    def pack(self, params: dict) -> torch.Tensor:
        S = params["v"].shape[0]
        v = params["v"].detach().permute(0, 3, 1, 2).reshape(S, -1)
        if self.spec.kind == "plain":
            return v.contiguous()
        z = params["z"].detach().reshape(S, -1)
        return torch.cat([v, z], 1).contiguous()

    def unpack(self, theta: torch.Tensor) -> dict:
        sp = self.spec
        S = theta.shape[0]
        v = theta[:, :sp.Dv].view(S, sp.C_ctrl, sp.M, sp.T - 1).permute(0, 2, 3, 1)
        out = {"v": v.contiguous()}
        if sp.kind == "mosse":
            out["z"] = theta[:, sp.Dv:].reshape(S, sp.N + 1, sp.M, sp.T).contiguous()
        return out

    def lr(self, lr: dict) -> torch.Tensor:
        sp = self.spec
        parts = [torch.full((sp.Dv,), float(lr["v"]), dtype=torch.float64)]
        if sp.kind == "mosse":
            parts.append(torch.full((sp.Dz,), float(lr["z"]), dtype=torch.float64))
        return torch.cat(parts)


# -------------------------------------------------------------------------------- the step
_COMPILED: dict = {}  # (spec, dynamics key, options) -> the compiled step function


def _dynamics_key(dynamics) -> tuple:
    """What identifies a dynamics model for the graph cache: its class and attributes (the
    instance itself when an attribute is not a plain number or string, e.g. a tensor)."""
    attrs = vars(dynamics)
    if not all(isinstance(v, int | float | str | bool) for v in attrs.values()):
        return ("instance", id(dynamics))
    return (type(dynamics).__module__, type(dynamics).__qualname__, tuple(sorted(attrs.items())))


class CompiledStep:
    """The compiled iteration for one problem shape (module docstring).

    Args:
        problem: the batch (padded agents are masked, as in the eager solver).
        settings: the solver settings (learning rates, temperature, objective weights).
        kind: ``"plain"`` (:func:`~ergosense.core.optimise.optimise_plain`) or ``"mosse"``.
        targets: ``(S, N)`` per-sensor sample counts for the budget term (MO-SS-E), or ``None``.
        plateaus: ``(patience, tolerance)`` of each Plateau stopping rule, in order.
        options: :class:`CompileOptions`.
        compile: ``False`` runs the same step eagerly (the reference for the compiled one).
        rows: pad the batch to this many rows (copies of the first setup; :func:`bucket_size`).

    ``init(params) -> state``, ``advance(state, upto)``/``run(state, n)`` and ``params(state)``
    work on :class:`_State` tuples; the compiled function is shared by every step of the same
    spec, dynamics and options in the process.
    """

    def __init__(self, problem: Problem, settings: SolverSettings, kind: str, *,
                 targets: torch.Tensor | None = None, plateaus: Sequence = (),
                 options: CompileOptions | None = None, compile: bool = True,
                 rows: int | None = None):
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
        options = options or CompileOptions()
        o = settings.objective
        S = problem.n_setups
        self.rows = rows or S
        self.problem = problem
        self.options = options
        self.spec = _Spec(
            kind=kind, S=self.rows, M=problem.max_agents, T=problem.T,
            N=problem.n_objectives, K=problem.basis.K,
            C_ctrl=problem.dynamics.control_dim, dtype=problem.dtype,
            lengths=tuple(float(x) for x in problem.domain.lengths), dt=float(problem.dt),
            temperature=float(settings.temperature), exclusive=problem.one_sensor_at_a_time,
            pooled=o.normalisation == "pooled", has_past=getattr(problem, "past", None) is not None,
            has_targets=targets is not None and kind == "mosse", beta=float(o.beta),
            budget_weight=float(o.budget_weight), boundary_weight=float(o.boundary_weight),
            control_weight=float(o.control_weight),
            binarise=float(o.binarise) if kind == "mosse" else 0.0,
            plateaus=tuple((int(p), float(t)) for p, t in plateaus), chunk=options.chunk)
        self.layout = _Layout(self.spec)
        self.data = self._data(problem, settings, targets)
        self.dynamics = problem.dynamics
        # dynamic shapes inside a while_loop body fail to lower in torch 2.13; uncompiled, the
        # plain Python loop of the chunk function is the cheaper eager path
        self.loop = compile and options.loop and not options.dynamic and _loop_available()
        fn = (_loop_fn if self.loop else _chunk_fn)(self.spec, self.dynamics)
        self.compiled = compile
        if compile:
            key = (self.spec, _dynamics_key(self.dynamics), options)
            if key not in _COMPILED:
                _raise_recompile_limit()
                _COMPILED[key] = torch.compile(fn, fullgraph=True, dynamic=options.dynamic,
                                               options=_inductor_options(options))
            fn = _COMPILED[key]
        self.fn = fn

    # ------------------------------------------------------------------ data
    def _data(self, problem: Problem, settings: SolverSettings, targets) -> _Data:
        sp = self.spec
        dtype = problem.dtype

        def rows(t):  # pad the batch axis to ``self.rows`` with copies of the first setup
            if t.shape[0] == self.rows:
                return t.contiguous()
            pad = t[:1].expand(self.rows - t.shape[0], *t.shape[1:])
            return torch.cat([t, pad], 0).contiguous()

        mask = problem.agent_mask.to(dtype)
        opts = option_mask(problem.sensor_mask, problem.agent_mask).transpose(1, 2).unsqueeze(-1)
        onboard = (problem.sensor_mask & problem.agent_mask.unsqueeze(-1)).to(dtype)
        if sp.kind == "mosse":
            xi = torch.cat([problem.xi, problem.xi_combined[:, None]], 1)
        else:
            xi = problem.xi_combined[:, None]
        S = problem.n_setups
        C = sp.channels
        past_raw = torch.zeros(S, C, sp.K, sp.K, dtype=dtype)
        past_totals = torch.zeros(S, C, dtype=dtype)
        past = getattr(problem, "past", None)
        if past is not None:
            raw, tot = past.raw.to(dtype), past.totals.to(dtype)
            past_raw, past_totals = (raw, tot) if sp.kind == "mosse" else (raw[:, -1:],
                                                                           tot[:, -1:])
        q = (targets.to(dtype) if targets is not None
             else torch.zeros(S, sp.N, dtype=dtype))
        lr = {"v": settings.lr, "z": settings.lr_sensing}
        return _Data(
            start=rows(problem.start_states), mask=rows(mask), opts=rows(opts),
            onboard=rows(onboard.transpose(1, 2).unsqueeze(-1)), xi=rows(xi.to(dtype)),
            n=rows(problem.n_samples.to(dtype)), targets=rows(q), past_raw=rows(past_raw),
            past_totals=rows(past_totals),
            Lambda=metric_weights_tensor(sp.K, dtype, problem.device).clone(),
            tables=tuple(t.clone() for t in axis_tables(sp.K, problem.domain.lengths, dtype,
                                                          problem.device)),
            lr=self.layout.lr(lr),
            ramp_steps=torch.tensor(float(max(1, settings.iterations - 1)), dtype=torch.float64),
            bias1=_bias_table(BETA1, False), bias2_sqrt=_bias_table(BETA2, True),
        )

    # ------------------------------------------------------------------ state
    def init(self, params: dict) -> _State:
        """The state of a fresh run from ``params`` (``"v"`` ``(S, M, T-1, C)``, and for
        MO-SS-E ``"z"`` the channels-first logits ``(S, N + 1, M, T)``)."""
        theta = self.layout.pack(params)
        S = theta.shape[0]
        if S != self.rows:
            theta = torch.cat([theta, theta[:1].expand(self.rows - S, -1)], 0)
        R = max(1, len(self.spec.plateaus))
        n = self.rows
        return _State(
            theta=theta, m=torch.zeros_like(theta), v2=torch.zeros_like(theta),
            held=theta.clone(), diverged=torch.zeros(n, dtype=torch.bool),
            stopped=torch.zeros(n, dtype=torch.bool),
            diverged_at=torch.full((n,), -1, dtype=torch.int64),
            stopped_at=torch.full((n,), -1, dtype=torch.int64),
            best=torch.full((R, n), float("inf"), dtype=theta.dtype),
            since=torch.zeros((R, n), dtype=torch.int64),
            it=torch.zeros((), dtype=torch.float64),
            loss=torch.full((n,), float("nan"), dtype=theta.dtype))

    def advance(self, state: _State, upto: int) -> _State:
        """Iterate until ``it == upto`` or every setup is frozen (then ``it`` is the number of
        iterations the eager solver would have taken)."""
        limit = torch.tensor(float(upto), dtype=torch.float64)
        while True:
            before = int(state.it)
            state = self.fn(state, self.data, limit)
            after = int(state.it)
            if self.loop or after >= upto or after < before + self.spec.chunk:
                return state

    def run(self, state: _State, iterations: int) -> _State:
        """``iterations`` more iterations (fewer if every setup freezes)."""
        return self.advance(state, int(state.it) + int(iterations))

    def params(self, state: _State) -> dict:
        """The parameters of ``state`` in the engine's layout, the padding rows dropped."""
        S = self.problem.n_setups
        return {k: v[:S] for k, v in self.layout.unpack(state.theta).items()}


_BIAS: dict = {}


def _bias_table(beta: float, root: bool) -> torch.Tensor:
    """``1 - beta^t`` (or its square root) for ``t = 1 .. MAX_ITERATIONS`` in float64, as torch's
    Adam computes them (``1 - beta ** step`` in double)."""
    key = (beta, root)
    if key not in _BIAS:
        t = np.arange(1, MAX_ITERATIONS + 1, dtype=np.float64)
        b = 1.0 - np.power(beta, t)
        _BIAS[key] = torch.from_numpy(np.sqrt(b) if root else b)
    return _BIAS[key]


def _inductor_options(options: CompileOptions) -> dict | None:
    """``torch.compile(options=...)`` for ``options`` (a mode's settings plus ``cpp_wrapper``:
    torch takes either a mode or options, not both)."""
    out = {}
    if options.mode not in (None, "default"):
        import torch._inductor

        out.update(torch._inductor.list_mode_options(options.mode))
    if options.cpp_wrapper:
        out["cpp_wrapper"] = True
    return out or None


def _raise_recompile_limit(limit: int = 64) -> None:
    """Each distinct shape / settings is one entry of the step's dynamo cache (default limit 8,
    beyond which dynamo silently runs eagerly); allow more."""
    cfg = torch._dynamo.config
    for name in ("recompile_limit", "cache_size_limit"):
        if hasattr(cfg, name) and getattr(cfg, name) < limit:
            setattr(cfg, name, limit)


# -------------------------------------------------------------------------------- the engine hook
def unsupported(problem: Problem, settings: SolverSettings, kind: str, stopping: Sequence = (),
                callbacks: Sequence = ()) -> str | None:
    """Why the compiled step cannot run this solve (``None``: it can)."""
    if kind not in KINDS:
        return f"unknown kind {kind!r}"
    if not _compile_available():
        return "torch.compile is not available on this platform"
    if problem.device.type != "cpu":
        return "the compiled step is measured on the CPU only"
    if problem.dtype not in (torch.float32, torch.float64):
        return f"dtype {problem.dtype}"
    if settings.iterations > MAX_ITERATIONS:
        return f"more than {MAX_ITERATIONS} iterations"
    for obj, known, label in ((settings, _SOLVER_FIELDS, "settings"),
                              (settings.objective, _OBJECTIVE_FIELDS, "objective"),
                              (problem, _PROBLEM_FIELDS, "problem")):
        for f in dataclasses.fields(obj):
            if f.name not in known and not _is_default(f, getattr(obj, f.name)):
                return f"{label}.{f.name} is not implemented by the compiled step"
    for rule in stopping:
        if type(rule) is not Plateau or rule.best is not None:
            return f"stopping rule {rule!r} (only fresh Plateau rules compile)"
    return None


def _is_default(f: dataclasses.Field, value) -> bool:
    if f.default is not dataclasses.MISSING:
        default = f.default
    elif f.default_factory is not dataclasses.MISSING:
        default = f.default_factory()
    else:
        return False
    try:
        return value is default or bool(value == default)
    except Exception:  # noqa: BLE001 - e.g. tensors: not comparable to a default, not default
        return False


def _compile_available() -> bool:
    try:
        import torch._dynamo

        return bool(torch._dynamo.is_dynamo_supported())
    except Exception:  # noqa: BLE001 - any import or platform failure means: not available
        return False


def wanted(problem: Problem, settings: SolverSettings, mode: str | None = None) -> bool:
    """Whether ``mode`` (default ``settings.compile``) asks for the compiled step on this
    problem: ``"true"``; ``"false"``; ``"auto"``: when this solve's estimated eager time
    (:func:`estimated_eager_seconds`) is at least :data:`AUTO_COMPILE_SECONDS`, i.e. when a
    compile pays for itself within the solve. The choice depends on the solve alone (never on
    what the process solved before), so the same config always gives the same numbers."""
    return _decide(problem, settings, mode)


def estimated_eager_seconds(problem: Problem, settings: SolverSettings) -> float:
    """The eager engine's time for this solve: ``iterations * (fixed + per_point * S M T)``
    (:data:`EAGER_FIXED_SECONDS`, :data:`EAGER_POINT_SECONDS`; ``benchmarks/engine.py``)."""
    points = problem.n_setups * problem.max_agents * problem.T
    return settings.iterations * (EAGER_FIXED_SECONDS + EAGER_POINT_SECONDS * points)


def _shape_key(problem: Problem) -> tuple:
    return (problem.n_setups, problem.max_agents, problem.T, problem.n_objectives,
            problem.basis.K, problem.dtype)


def _decide(problem: Problem, settings: SolverSettings, mode) -> bool:
    mode = compile_mode(mode or settings.compile)
    if mode != "auto":
        return mode == "true"
    return estimated_eager_seconds(problem, settings) >= AUTO_COMPILE_SECONDS


_WARNED: set = set()
_FAILED: dict = {}  # (shape, kind, options) -> why compiling failed (not tried again)
# with callbacks, the compiled solve hands back to the host every this many iterations (the
# callbacks then see each iteration of the segment, with the state at its end)
CALLBACK_SEGMENT = 10


def _segments(total: int, every: int, callback_every: int) -> list[int]:
    """Where a compiled solve returns to the host: after iteration ``k every`` (its loss goes
    into the history: segment ends ``k every + 1``), every ``callback_every`` iterations, and at
    ``total``."""
    ends = {total}
    if every:
        ends |= {k + 1 for k in range(0, total, every)}
    if callback_every:
        ends |= set(range(callback_every, total, callback_every))
    return sorted(e for e in ends if 0 < e <= total)


def solve(solver: Solver, problem: Problem, params: dict, lr: dict, *, kind: str,
          targets: torch.Tensor | None = None, mode: str | None = None,
          options: CompileOptions | None = None) -> SolverResult:
    """``solver.solve(params, lr)`` through the compiled step where it applies, else eagerly.

    The drop-in for the optimisers (``optimise_plain``: ``kind="plain"``, ``params = {"v": v0}``;
    ``optimise_mosse``: ``kind="mosse"``, ``params = {"v": v0, "z": z_leaf}``). ``solver`` is the
    one the optimiser built: its ``loss_fn`` gives the final record (so the record's terms are
    the engine's own), its callbacks and stopping rules are honoured. A parameter that is a leaf
    requiring grad is updated in place, as :meth:`Solver.init` does. If compiling fails, the
    step is tried once more with one call per iteration (``loop=False``), then the eager solver
    runs (a warning says why, once per reason; a failed shape is not compiled again).

    Args:
        mode: ``"true"``, ``"false"``, ``"auto"`` (:func:`wanted`); default
            ``settings.compile``.
        options: :class:`CompileOptions`.
    """
    settings = solver.settings
    if not _decide(problem, settings, mode):
        return solver.solve(params, lr)
    reason = unsupported(problem, settings, kind, solver.stopping, solver.callbacks)
    options = options or CompileOptions()
    tries = [options] + ([dataclasses.replace(options, loop=False)] if options.loop else [])
    for opts in tries if reason is None else ():
        key = (_shape_key(problem), kind, opts)
        if key in _FAILED:
            reason = _FAILED[key]
            continue
        try:
            return _solve_compiled(solver, problem, params, lr, kind, targets, opts)
        except Exception as e:  # noqa: BLE001 - any compile failure: next try, then eager
            reason = _FAILED[key] = f"compiling failed ({type(e).__name__}: {str(e)[:200]})"
    if reason not in _WARNED:
        _WARNED.add(reason)
        warnings.warn(f"compiled step not used: {reason}; solving eagerly", stacklevel=2)
    return solver.solve(params, lr)


def _solve_compiled(solver: Solver, problem: Problem, params: dict, lr: dict, kind: str,
                    targets, options: CompileOptions | None, compile: bool = True
                    ) -> SolverResult:
    settings = solver.settings
    options = options or CompileOptions()
    S = problem.n_setups
    rows = bucket_size(S) if options.bucket else S
    plateaus = [(r.patience, r.tolerance) for r in solver.stopping]
    step = CompiledStep(problem, settings, kind, targets=targets, plateaus=plateaus,
                        options=options, rows=rows, compile=compile)
    state = step.init(params)
    total = settings.iterations
    record = SolverState(params={}, optimizer=None, held={}, diverged=state.diverged[:S],
                         stopped=state.stopped[:S], diverged_at=state.diverged_at[:S],
                         stopped_at=state.stopped_at[:S], name=solver.name)
    every, callbacks = settings.log_every, solver.callbacks
    it = 0
    for upto in _segments(total, every, CALLBACK_SEGMENT if callbacks else 0):
        state = step.advance(state, upto)  # the first call compiles (and may fail: eager next)
        if it == 0:  # callbacks hear of the run once the compiled step has run
            for cb in callbacks:
                if hasattr(cb, "on_start"):
                    cb.on_start(record, total)
        done = int(state.it)
        if every and (done - 1) % every == 0 and done > it:
            record.history.append((done - 1, state.loss[:S].cpu().numpy()))
        if callbacks:
            record.params = step.params(state)
            record.loss = state.loss[:S]
            _sync_record(record, state, S)
            for j in range(it, done):
                record.iteration = j + 1
                for cb in callbacks:
                    if hasattr(cb, "on_step"):
                        cb.on_step(record)
        stopped_early = done < upto
        it = done
        if stopped_early or record.halt:
            break
    record.iteration = it
    final = step.params(state)
    held = {k: v[:S] for k, v in step.layout.unpack(state.held).items()}
    record.params = {}
    for name, value in final.items():
        p = params[name]
        if isinstance(p, torch.Tensor) and p.requires_grad and p.is_leaf:
            with torch.no_grad():
                p.copy_(value)
            record.params[name] = p
        else:
            record.params[name] = value
    record.held = held
    _sync_record(record, state, S)
    for cb in solver.callbacks:
        if hasattr(cb, "on_end"):
            cb.on_end(record)
    return solver.result(record)


def _sync_record(record: SolverState, state: _State, S: int) -> None:
    record.diverged = state.diverged[:S].clone()
    record.stopped = state.stopped[:S].clone()
    record.diverged_at = state.diverged_at[:S].clone()
    record.stopped_at = state.stopped_at[:S].clone()


# ------------------------------------------------------------------------ standalone optimisers
def optimise_plain_compiled(problem: Problem, settings: SolverSettings, v0: torch.Tensor, *,
                            mode: str = "true", options: CompileOptions | None = None,
                            callbacks=(), stopping=()) -> SolverResult:
    """Plain ergodic trajectories from parameters ``v0`` ``(S, M, T-1, C)`` (one team size):
    the record of ``optimise_plain``'s solve."""
    from .optimise import _solver, plain_loss

    solver = _solver(plain_loss(problem, settings), settings, callbacks, stopping, "ergodic")
    return solve(solver, problem, {"v": v0}, {"v": settings.lr}, kind="plain", mode=mode,
                 options=options)


def optimise_mosse_compiled(problem: Problem, settings: SolverSettings, v0: torch.Tensor,
                            z0: torch.Tensor, *, targets: torch.Tensor | None = None,
                            mode: str = "true", options: CompileOptions | None = None,
                            callbacks=(), stopping=()) -> SolverResult:
    """MO-SS-E from parameters ``v0`` ``(S, M, T-1, C)`` and channels-first logits ``z0``
    ``(S, N + 1, M, T)`` (one team size): the record of ``optimise_mosse``'s solve
    (``record.params["z"]`` channels-first)."""
    from .optimise import _solver, mosse_loss

    solver = _solver(mosse_loss(problem, settings, targets), settings, callbacks, stopping,
                     "mo-ss-e")
    return solve(solver, problem, {"v": v0, "z": z0}, {"v": settings.lr, "z": settings.lr_sensing},
                 kind="mosse", targets=targets, mode=mode, options=options)


def initial_parameters(problem: Problem, settings: SolverSettings) -> dict:
    """The engine's seeded initial parameters: ``{"v": (S, M, T-1, C), "z": (S, N + 1, M, T)}``
    (the logits channels-first, as ``optimise_mosse`` stores them)."""
    from .optimise import initial_controls, seeded_logits

    return {"v": initial_controls(problem, settings),
            "z": seeded_logits(problem, settings).permute(0, 3, 1, 2).contiguous()}


__all__ = [
    "AUTO_COMPILE_SECONDS", "COMPILE_MODES", "CompileOptions", "CompiledStep", "bucket_size",
    "estimated_eager_seconds", "initial_parameters", "optimise_mosse_compiled",
    "optimise_plain_compiled", "solve", "unsupported", "wanted",
]
