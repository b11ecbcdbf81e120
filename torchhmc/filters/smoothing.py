"""Offline smoothing of a particle filter's stored clouds: the marginal
forward-filtering backward-smoothing pass (FFBSm) and its fixed-lag form.

The filter leaves one weighted cloud per frame, ``{x_t^i, w_t^i}`` (its final
set: the particles and normalised weights that make the filtered estimate).
With a transition density ``f(x' | x)`` the smoothed weights of frame t given
every frame up to ``T - 1`` are, from ``t = T - 2`` down (Doucet, Godsill and
Andrieu 2000; the marginal smoother of Briers, Doucet and Maskell's review):

    w_{t|T}^i  =  w_t^i  sum_j  w_{t+1|T}^j f(x_{t+1}^j | x_t^i) / sum_k w_t^k f(x_{t+1}^j | x_t^k)

starting from ``w_{T-1|T} = w_{T-1}``. The particles stay the filter's; only
their weights change, and the smoothed estimate is the weighted mean
``sum_i w_{t|T}^i x_t^i``, as the filtered one is. The fixed-lag form
(``lag:L``) gives frame t the weights of the same recursion run back from
frame ``t + L`` alone (the frames a delay of L frames can see), so frame t's
estimate reads frames up to ``t + L``.

Cost: one (N, N) matrix of log-densities per frame pair, and the predictive
log-sum-exp over it, built once for a block of frame pairs (also for the fixed
lag, which keeps the L latest in memory), then one log-sum-exp over it per
backward step (one step per frame, L per frame for the fixed lag). All in log
space and float64; no loop over particles, a loop over frames.

With more than one tracking pass (``passes:K``, torchhmc.pipeline.passes) the support
of frame t is the union of every pass's final cloud there, each point weighed by its
full likelihood: a discrete hidden Markov model on those points, whose filtering
weights come from :func:`grid_log_weights` (the forward recursion
``a_t^i ~ p(y_t | x_t^i) sum_j a_{t-1}^j f(x_t^i | x_{t-1}^j)``) and whose smoothed
weights from the same backward recursion as above: with the grid's own filtering
weights it is that model's forward-backward pass (Rabiner's, written as the marginal
smoother), so a pose the second pass found and the first missed can carry the estimate.

The transition density (:class:`Transition`) is the filter's per-frame random
walk per DOF with its joint limits: Gaussian inside them; with ``clamp`` a
DOF sitting at a limit has the probability mass the clamp put there
(``Phi((lower - x) / s)``); with ``reflect`` the walk's density plus its
mirror images in the two limits (the nearest fold of each; farther folds are
left out). A point mass and a density never meet in one normalisation: the
recursion normalises over the previous frame's particles for each fixed
``x_{t+1}^j``, whose DOFs at limits are the same for every term. DOFs the
filter never moves (std 0 or lower == upper) are constant along every
particle's history and are left out. :func:`filter_transition` reads the std
from a filter, with the rule written there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch

from torchhmc.body.limits import LimitMode
from torchhmc.errors import InputError
from torchhmc.filters.base import ParticleFilter
from torchhmc.filters.state import normalise_log_weights

SmoothingMethod = Literal["none", "ffbs", "lag", "passes", "fit"]

#: ``fit``'s defaults: Adam steps per frame, and the temporal term's weight.
FIT_STEPS = 30
FIT_TEMPORAL = 0.0

#: Elements of the (rows, N, D) temporary the density builds at most at once.
CHUNK_ELEMENTS = 4_000_000


@dataclass(frozen=True)
class Smoothing:
    """What offline smoothing to do: ``none``, ``ffbs`` (every frame given all of
    them), ``lag`` (frame t given frames up to t + ``lag``, lag >= 1) or ``passes``
    (``passes`` >= 2 tracking passes, forwards and backwards in turn, and every frame
    given all of them over the union of their clouds: torchhmc.pipeline.passes) or
    ``fit`` (the filtered estimate fitted to the silhouettes by ``steps`` gradient
    steps, with a temporal term of weight ``temporal``: torchhmc.pipeline.fit_pass)."""

    method: SmoothingMethod = "none"
    lag: int = 0
    passes: int = 1
    steps: int = FIT_STEPS
    temporal: float = FIT_TEMPORAL

    @property
    def enabled(self) -> bool:
        return self.method != "none"

    @property
    def keeps_clouds(self) -> bool:
        """Whether the method smooths the forward run's clouds (``fit`` reads the
        estimate and the frames instead)."""
        return self.method not in ("none", "fit")

    def __str__(self) -> str:
        if self.method == "fit":
            return f"fit:{self.steps}:{self.temporal:g}"
        if self.method == "lag":
            return f"lag:{self.lag}"
        return f"passes:{self.passes}" if self.method == "passes" else self.method


def parse_smoothing(value: object, source: str | None = None, key: str = "smooth") -> Smoothing:
    """A :class:`Smoothing` from ``none``, ``ffbs``, ``lag:N`` (N an integer >= 1),
    ``passes:K`` (K an integer >= 2) or ``fit`` (``fit:S``, ``fit:S:W``: S steps, an
    integer >= 1, and the temporal weight W >= 0), or a Smoothing itself; anything
    else is an InputError naming ``source`` and ``key``."""
    if isinstance(value, Smoothing):
        return value
    expected = (
        "expected none, ffbs, lag:N (N an integer >= 1), passes:K (K an integer >= 2) or "
        "fit[:S[:W]] (S steps >= 1, W a temporal weight >= 0)"
    )
    if value is None or value is False:
        return Smoothing()
    if not isinstance(value, str):
        raise InputError(source, key, f"got {value!r}, {expected}")
    text = value.strip().lower()
    if text in ("none", "ffbs"):
        return Smoothing(text)  # type: ignore[arg-type]
    if text.startswith("lag:"):
        digits = text[4:].strip()
        if digits.isdigit() and int(digits) >= 1:
            return Smoothing("lag", int(digits))
    if text.startswith("passes:"):
        digits = text[7:].strip()
        if digits.isdigit() and int(digits) >= 2:
            return Smoothing("passes", passes=int(digits))
    if text == "fit" or text.startswith("fit:"):
        fit = _fit_smoothing(text.split(":")[1:])
        if fit is not None:
            return fit
    raise InputError(source, key, f"got {value!r}, {expected}")


def _fit_smoothing(parts: list[str]) -> Smoothing | None:
    """``fit``'s Smoothing from the parts after ``fit:`` (steps, weight), None if bad."""
    if len(parts) > 2 or (parts and not parts[0].strip().isdigit()):
        return None
    steps = int(parts[0]) if parts else FIT_STEPS
    try:
        weight = float(parts[1]) if len(parts) == 2 else FIT_TEMPORAL
    except ValueError:
        return None
    if steps < 1 or not math.isfinite(weight) or weight < 0:
        return None
    return Smoothing("fit", steps=steps, temporal=weight)


@dataclass(frozen=True)
class Transition:
    """The per-frame random walk ``x' = limits(x + std * e)`` as a density.

    std: (D,) per frame (radians, metres); lower, upper: (D,) the joint limits;
    limit_mode: how the filter brings a move back into them.
    """

    std: torch.Tensor
    lower: torch.Tensor
    upper: torch.Tensor
    limit_mode: LimitMode = "clamp"

    def __post_init__(self) -> None:
        if self.std.ndim != 1 or self.lower.shape != self.std.shape:
            raise ValueError("std, lower and upper must be (D,) tensors of one shape")
        if self.upper.shape != self.std.shape or bool((self.std < 0).any()):
            raise ValueError("std must be >= 0 and upper (D,) like std")
        if self.limit_mode not in ("clamp", "reflect"):
            raise ValueError(f"limit_mode: got {self.limit_mode!r}, expected clamp or reflect")

    @property
    def moving(self) -> torch.Tensor:
        """The DOF indices (K,) the walk moves: std > 0 and lower < upper."""
        return torch.nonzero((self.std > 0) & (self.upper > self.lower)).flatten()

    def log_density(self, x_next: torch.Tensor, x_prev: torch.Tensor) -> torch.Tensor:
        """log f(x_next^j | x_prev^i) (R, Nn, Np) float64 for x_next (R, Nn, D) and
        x_prev (R, Np, D), over the moving DOFs (the others are left out: constant)."""
        dofs = self.moving.to(x_next.device)
        a = x_next[..., dofs].double()  # (R, Nn, K)
        b = x_prev[..., dofs].double()  # (R, Np, K)
        s = self.std.to(a.device, torch.float64)[dofs]
        lo = self.lower.to(a.device, torch.float64)[dofs]
        hi = self.upper.to(a.device, torch.float64)[dofs]
        if self.limit_mode == "clamp":
            return _clamped_log_density(a, b, s, lo, hi)
        rows = max(1, CHUNK_ELEMENTS // max(1, b.shape[1] * max(1, dofs.numel())))
        parts = [
            _reflected_log_density(a[:, r : r + rows], b, s, lo, hi)
            for r in range(0, a.shape[1], rows)
        ]
        return torch.cat(parts, dim=1)


def _log_norm(s: torch.Tensor) -> torch.Tensor:
    """log of the Gaussian's normalising constant per DOF (K,): -log s - log(2 pi) / 2."""
    return -torch.log(s) - 0.5 * math.log(2.0 * math.pi)


def _clamped_log_density(
    a: torch.Tensor, b: torch.Tensor, s: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor
) -> torch.Tensor:
    """The clamped walk's log-density (R, Nn, Np) of a (R, Nn, K) given b (R, Np, K), by
    matrix products (no (Nn, Np, K) temporary): for each a^j, the DOFs inside the limits
    add the Gaussian's log-density, those at a limit the log of the mass clamped there."""
    at_lo, at_hi = a <= lo, a >= hi
    inside = (~(at_lo | at_hi)).double()  # (R, Nn, K)
    an, bn = a / s, b / s
    # sum_k inside_jk (-(a_jk - b_ik)^2 / 2 s_k^2 + log_norm_k), expanded into products
    quad = (
        (inside * an * an).sum(-1, keepdim=True)
        + inside @ (bn * bn).transpose(1, 2)
        - 2.0 * (inside * an) @ bn.transpose(1, 2)
    )
    out = -0.5 * quad + (inside * _log_norm(s)).sum(-1, keepdim=True)
    mass_lo = torch.special.log_ndtr((lo - b) / s)  # (R, Np, K): P(x + s e <= lo)
    mass_hi = torch.special.log_ndtr((b - hi) / s)  # P(x + s e >= hi)
    out = out + at_lo.double() @ mass_lo.transpose(1, 2) + at_hi.double() @ mass_hi.transpose(1, 2)
    return out


def _reflected_log_density(
    a: torch.Tensor, b: torch.Tensor, s: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor
) -> torch.Tensor:
    """The reflected walk's log-density (R, n, Np) of a block a (R, n, K) given b
    (R, Np, K): the direct move and its mirror images in the two limits, per DOF."""
    an, bn = a[:, :, None, :], b[:, None, :, :]  # (R, n, 1, K), (R, 1, Np, K)

    def gauss(diff: torch.Tensor) -> torch.Tensor:
        return -0.5 * (diff / s) ** 2 + _log_norm(s)

    terms = torch.logsumexp(
        torch.stack([gauss(an - bn), gauss(2.0 * lo - an - bn), gauss(2.0 * hi - an - bn)]),
        dim=0,
    )
    return terms.sum(dim=-1)


def predictive_log_density(log_w: torch.Tensor, log_f: torch.Tensor) -> torch.Tensor:
    """log sum_k w_t^k f(x_{t+1}^j | x_t^k) (..., Nn): the filter's prediction of frame
    t+1 at its particles, from frame t's log-weights (..., Np) and log f (..., Nn, Np)."""
    return torch.logsumexp(log_w.double()[..., None, :] + log_f, dim=-1)


#: The backward sum's fast path (matrix products of exp-scaled densities) stands when
#: every run's total is above this, in its own scale; else the exact log-sum-exp runs.
FAST_PATH_FLOOR = 1e-200


def scaled_density(log_f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """log f (..., Nn, Np) as (M (..., Nn), E (..., Nn, Np)): M_j = max_i log f_ji and
    E_ji = exp(log f_ji - M_j) in [0, 1], for :func:`backward_step`'s fast path."""
    top = log_f.amax(dim=-1)
    top = torch.where(torch.isfinite(top), top, torch.zeros_like(top))
    return top, torch.exp(log_f - top[..., None])


def backward_step(
    log_w: torch.Tensor,
    log_w_next_smoothed: torch.Tensor,
    log_f: torch.Tensor,
    log_den: torch.Tensor | None = None,
    scaled: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> torch.Tensor:
    """One step of the recursion: frame t's filtered log-weights (R, Np), frame t+1's
    smoothed log-weights (R, Nn) and log f(x_{t+1}^j | x_t^i) (R, Nn, Np) -> frame t's
    smoothed log-weights (R, Np), normalised. ``log_den`` (R, Nn) is
    :func:`predictive_log_density` (computed here when None). A run whose result has
    no finite weight (every filtered weight -inf) keeps its filtered weights.

    ``scaled``: :func:`scaled_density` of log_f; then the sum over j is a matrix
    product, sum_j exp(v_j - max v) E_ji with v_j = ratio_j + M_j, exact but for the
    terms that underflow (below e^-745 of the largest); where a run's total falls
    under FAST_PATH_FLOOR the exact log-sum-exp is taken instead.

    The new weights sum to sum_j w_{t+1|T}^j = 1 by construction; they are normalised
    again only against rounding."""
    log_w = log_w.double()
    if log_den is None:
        log_den = predictive_log_density(log_w, log_f)
    ratio = log_w_next_smoothed.double() - log_den
    ratio = torch.where(torch.isfinite(log_den), ratio, torch.full_like(ratio, -torch.inf))
    out = None
    if scaled is not None:
        top, e = scaled
        v = ratio + top  # (R, Nn)
        v_max = v.amax(dim=-1, keepdim=True)
        if bool(torch.isfinite(v_max).all()):
            s = torch.bmm(torch.exp(v - v_max)[:, None, :], e)[:, 0]  # (R, Np)
            total = (torch.exp(log_w) * s).sum(dim=-1)
            if bool((total > FAST_PATH_FLOOR).all()):
                out = log_w + v_max + torch.log(s)
    if out is None:
        out = log_w + torch.logsumexp(ratio[:, :, None] + log_f, dim=1)  # (R, Np)
    finite = torch.isfinite(torch.logsumexp(out, dim=-1, keepdim=True))
    return torch.where(finite, normalise_log_weights(out), log_w)


#: Elements of the frame pairs' (pairs, R, N, N) log-densities built at once (float64).
PAIR_ELEMENTS = 8_000_000


class _FramePairs:
    """log f(x_{s+1} | x_s) (R, Nn, Np), the predictive (R, Nn) and the scaled density
    (:func:`scaled_density`) of each frame pair s,
    built for several pairs at once (fewer, larger tensor calls: the loop over frames
    stays short) and dropped once no later step needs them."""

    def __init__(
        self, particles: torch.Tensor, log_weights: torch.Tensor, transition: Transition
    ) -> None:
        self.particles, self.log_weights, self.transition = particles, log_weights, transition
        runs, n = particles.shape[1], particles.shape[2]
        self.chunk = max(1, PAIR_ELEMENTS // max(1, runs * n * n))
        self.held: dict[int, tuple[torch.Tensor, ...]] = {}

    def __getitem__(self, s: int) -> tuple[torch.Tensor, ...]:
        """(log f, predictive, M, E) of pair s: see :func:`backward_step`."""
        if s not in self.held:  # the pairs s - chunk + 1 .. s, the next ones a backward pass needs
            first = max(0, s - self.chunk + 1)
            x = self.particles
            runs, n = x.shape[1], x.shape[2]
            log_f = self.transition.log_density(
                x[first + 1 : s + 2].flatten(0, 1), x[first : s + 1].flatten(0, 1)
            ).view(s + 1 - first, runs, n, n)
            log_den = predictive_log_density(self.log_weights[first : s + 1], log_f)
            top, e = scaled_density(log_f)
            for k in range(first, s + 1):
                i = k - first
                self.held[k] = (log_f[i], log_den[i], top[i], e[i])
        return self.held[s]

    def drop_from(self, s: int) -> None:
        """Forget the pairs s and later."""
        for k in [k for k in self.held if k >= s]:
            del self.held[k]


def smooth_log_weights(
    particles: torch.Tensor,
    log_weights: torch.Tensor,
    transition: Transition,
    smoothing: Smoothing,
) -> torch.Tensor:
    """The smoothed log-weights (T, R, N) float64 of the filtered clouds: particles
    (T, R, N, D) and normalised log-weights (T, R, N), frame by frame; see the module
    docstring. ``none`` returns the filtered log-weights.

    Memory: the frame pairs' log-densities and their exp-scaled copies, 2 R N^2
    float64 each, for up to PAIR_ELEMENTS / (R N^2) pairs at once (128 MB), plus
    the lag's L with ``lag:L``. ``passes:K`` smooths as ``ffbs`` does (its clouds
    are the passes' union and its weights :func:`grid_log_weights`)."""
    frames = particles.shape[0]
    filtered = log_weights.double()
    out = filtered.clone()
    if smoothing.method == "fit":
        raise ValueError("fit smooths no clouds: torchhmc.pipeline.fit_pass fits the estimate")
    if not smoothing.enabled or frames < 2:
        return out
    pairs = _FramePairs(particles, filtered, transition)
    if smoothing.method in ("ffbs", "passes"):
        for t in range(frames - 2, -1, -1):
            log_f, log_den, top, e = pairs[t]
            out[t] = backward_step(filtered[t], out[t + 1], log_f, log_den, (top, e))
            pairs.drop_from(t + 1)
        return out
    lag = smoothing.lag
    for t in range(frames - 2, -1, -1):
        end = min(t + lag, frames - 1)
        w = filtered[end]
        for s in range(end - 1, t - 1, -1):
            log_f, log_den, top, e = pairs[s]
            w = backward_step(filtered[s], w, log_f, log_den, (top, e))
        out[t] = w
        pairs.drop_from(t + lag - 1)  # frame t - 1's window ends at t - 1 + lag
    return out


def grid_log_weights(
    support: torch.Tensor, log_likelihood: torch.Tensor, transition: Transition
) -> torch.Tensor:
    """The filtering log-weights (T, R, M) float64, normalised, of the hidden Markov
    model whose states at frame t are the M points support[t] (T, R, M, D) and whose
    emission is their log-likelihood (T, R, M): ``a_0 ~ p(y_0 | x_0)`` (every point of
    the first frame equally likely before it), then the module docstring's forward
    recursion, one frame pair's (M, M) log-density at a time."""
    log_l = log_likelihood.double()
    out = torch.empty_like(log_l)
    out[0] = normalise_log_weights(log_l[0])
    for t in range(1, support.shape[0]):
        log_f = transition.log_density(support[t], support[t - 1])  # (R, M, M)
        out[t] = normalise_log_weights(log_l[t] + predictive_log_density(out[t - 1], log_f))
    return out


def weighted_mean(particles: torch.Tensor, log_weights: torch.Tensor) -> torch.Tensor:
    """sum_i w^i x^i (..., D) of particles (..., N, D) with normalised log-weights (..., N)."""
    w = torch.exp(log_weights).to(particles.dtype)
    return torch.einsum("...n,...nd->...d", w, particles)


def filter_transition(particle_filter: ParticleFilter, inflation: float = 1.0) -> Transition:
    """The smoother's transition density for ``particle_filter``: its own random walk,
    its std times ``inflation`` (1: the rule below as it is; other values only for
    the comparison in docs/benchmarks.md, "Offline smoothing").

    The rule (written before any smoothing run): per DOF the Gaussian whose
    variance is the sum of the variances of every move the filter makes on that
    DOF in one frame, as if no stage selected between them, no further inflation:

    - each layer l of the L layers (``layers``, 1 where the filter has none) moves
      with std ``sigma * noise_decay ** l``;
    - the children's std factors ``child_scale`` (PARTITIONED ANNEALED's ``scales``,
      used in turn) count by their mean square;
    - a refine stage (``refine_walk``) adds its own std times the same factors on
      its DOFs.

    DOFs outside the filter's partitions do not move (std 0). CONDENSATION,
    QRS and PARTITIONED [QRS] have one plain move: the walk's own std.
    """
    walk = particle_filter.dynamics
    layers = int(getattr(particle_filter, "layers", 1))
    decay = float(getattr(particle_filter, "noise_decay", 1.0))
    child = getattr(particle_filter, "child_scale", None)
    mean_square = 1.0 if child is None else float((child.double() ** 2).mean())
    layer_sum = sum(decay ** (2 * layer) for layer in range(layers))
    var = walk.std.double() ** 2 * layer_sum * mean_square
    refine = getattr(particle_filter, "refine_walk", None)
    if refine is not None:
        var = var + refine.std.double() ** 2 * mean_square
    moved = torch.zeros_like(var, dtype=torch.bool)
    moved[particle_filter.moved] = True
    if not (math.isfinite(inflation) and inflation > 0):
        raise ValueError(f"inflation: got {inflation!r}, expected a number > 0")
    std = torch.where(moved, var.sqrt() * inflation, torch.zeros_like(var)).to(walk.std.dtype)
    return Transition(std, walk.lower, walk.upper, walk.limit_mode)
