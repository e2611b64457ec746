"""The intrinsic tau guidance laws: tau-G (Eqs. 2, 4), tau-J (Eq. 5) and tau-H (Eqs. 6-7).

Convention (the paper's): the gap on one axis is ``x(t) = X(T) - X(t)``, with
``x0 = X(T) - X(0)`` and ``t`` in ``[0, T]``. Coupling ``tau_x = k * tau_intrinsic``
gives, in closed form, ``x(t) = x0 * g(s)`` with normalised time ``s = t / T`` and

- tau-G: ``g = (1 - s^2)^(1/k)``                              (Eq. 4)
- tau-J: ``g = (1 - s^3)^(1/k)``                              (Eq. 5)
- tau-H: ``g = h(s)^(1/k)``, ``h = sin(2 pi s)/(2 pi) - s + 1``   (Eqs. 6-7)

so ``xdot = x0 g'(s) / T`` and ``xddot = x0 g''(s) / T^2``. Everything here works on
the normalised gap ``g`` and its derivatives with respect to ``s``; all functions
broadcast over ``s`` and ``k`` (numpy arrays of any compatible shapes).

Numerics: every expression is evaluated in terms of ``e = 1 - s`` near the end
(``1 - s^2 = e (1 + s)``, ``1 - s^3 = e (1 + s + s^2)``, ``h = (a - sin a) / (2 pi)``
with ``a = 2 pi e`` by a series when ``a`` is small), so gap, rate and acceleration are
finite everywhere on ``[0, 1]`` and exactly 0 at ``s = 1`` for every admissible ``k``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

LAWS: tuple[str, ...] = ("tau-g", "tau-j", "tau-h")
"""The guidance laws, by the names used in missions and plan files."""

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class KRange:
    """Admissible coupling coefficients ``low < k < high`` (``<= high`` if ``high_closed``)."""

    low: float
    high: float
    high_closed: bool

    def contains(self, k: ArrayLike) -> NDArray[np.bool_]:
        """Element-wise membership."""
        k = np.asarray(k, dtype=float)
        upper = k <= self.high if self.high_closed else k < self.high
        return (k > self.low) & upper

    def __str__(self) -> str:
        return f"({self.low:g}, {self.high:g}{']' if self.high_closed else ')'}"


K_RANGE: dict[str, KRange] = {
    "tau-g": KRange(0.0, 0.5, False),
    "tau-j": KRange(0.0, 0.5, False),
    "tau-h": KRange(0.0, 1.0, True),
}
"""Coupling ranges in which gap, rate and acceleration all tend to 0 at ``t = T``."""


def _law(law: str) -> str:
    if law not in K_RANGE:
        raise ValueError(f"unknown tau law {law!r}; expected one of {', '.join(LAWS)}")
    return law


K_FLOOR = 1e-3
"""The smallest k gcs-tau evaluates, whatever the law: below it the peak factors pass 22 (speed)
and 750 (acceleration) times the mean, no plan within limits uses it, and double precision
loses the profile (at k = 1e-30 the computed peaks are 0). The planner searches from 0.05."""


def check_k(law: str, k: ArrayLike) -> None:
    """Raise ``ValueError`` naming the law, the offending k and the range if any k is outside
    the law's admissible range or below :data:`K_FLOOR`."""
    rng = K_RANGE[_law(law)]
    k = np.asarray(k, dtype=float)
    bad = ~rng.contains(k)
    if np.any(bad):
        first = float(k[bad].flat[0]) if k.ndim else float(k)
        raise ValueError(f"{law}: coupling coefficient k={first:g} is outside the admissible range {rng}")
    if np.any(k < K_FLOOR):
        raise ValueError(f"{law}: coupling coefficient k={float(np.min(k)):g} is below {K_FLOOR:g}, the smallest k gcs-tau evaluates")


_SERIES = tuple(1.0 / math.factorial(n) * (-1.0) ** ((n - 3) // 2) for n in range(15, 1, -2))
"""``a - sin(a) = a^3 (1/3! - a^2/5! + ... - a^12/15!)``: the coefficients, highest power first."""


def _one_minus_sin_series(a: Array) -> Array:
    """``a - sin(a)`` for ``0 <= a < 0.5`` without cancellation (truncation < 1e-16 relative)."""
    x2 = a * a
    acc = np.zeros_like(a)
    for c in _SERIES:  # Horner in a^2
        acc = acc * x2 + c
    return acc * x2 * a


def _h_gap(s: Array) -> tuple[Array, Array, Array]:
    """tau-H: ``a`` = 2 pi min(s, 1 - s), ``sin(a)`` and the normalised gap ``h(s)``.

    First half in ``s``: ``h = sin(a)/(2 pi) + 1 - s``; second half in ``e = 1 - s`` (exact
    for s >= 0.5): ``h = (a - sin a)/(2 pi)``, by its series where ``a < 0.5`` (only those
    elements: the series is the expensive part), so both ends are exact.
    """
    low = s < 0.5
    e = 1.0 - s
    a = np.where(low, s, e)
    a *= TWO_PI
    sin_a = np.sin(a)
    u = sin_a / TWO_PI  # first half: sin(a)/(2 pi) + (1 - s); in place (fewer temporaries, the same operations)
    u += e
    high = np.subtract(a, sin_a, out=e)  # second half: (a - sin a)/(2 pi)
    high /= TWO_PI
    np.copyto(u, high, where=~low)
    end = ~low & (a < 0.5)  # a mask, not indices into ravel(): that would be a copy for a non-contiguous s
    if end.any():
        u[end] = _one_minus_sin_series(a[end]) / TWO_PI
    return a, sin_a, u


def _base(law: str, s: Array) -> tuple[Array, Array, Array]:
    """Normalised intrinsic gap u(s) (u(0)=1, u(1)=0) and its derivatives in s."""
    e = 1.0 - s
    if law == "tau-g":
        u = e * (1.0 + s)
        return u, -2.0 * s, np.full_like(s, -2.0)
    if law == "tau-j":
        u = e * (1.0 + s + s * s)
        return u, -3.0 * s * s, -6.0 * s
    a, sin_a, u = _h_gap(s)
    du = -2.0 * np.sin(0.5 * a) ** 2  # cos(2 pi s) - 1
    ddu = np.where(s < 0.5, -TWO_PI * sin_a, TWO_PI * sin_a)  # -2 pi sin(2 pi s)
    return u, du, ddu


def intrinsic_gap(law: str, s: Array) -> Array:
    """The normalised intrinsic gap ``u(s)`` alone (as :func:`intrinsic`'s first output), for
    ``s`` already inside ``[0, 1]`` (not clipped here): what positions need, at a third of the cost."""
    law = _law(law)
    s = np.asarray(s, dtype=float)
    if law == "tau-g":
        return (1.0 - s) * (1.0 + s)
    if law == "tau-j":
        return (1.0 - s) * (1.0 + s + s * s)
    return _h_gap(s)[2]


def intrinsic(law: str, s: ArrayLike) -> tuple[Array, Array, Array]:
    """Normalised intrinsic gap ``G/G0``, ``J/J0`` or ``H/H0`` and its first two s-derivatives.

    ``s = t/T`` in ``[0, 1]``. Eq. 2 (tau-G), Eq. 5 (tau-J), Eq. 6 (tau-H).
    """
    s_arr = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    u, du, ddu = _base(_law(law), np.atleast_1d(s_arr).astype(float))
    shape = s_arr.shape
    return u.reshape(shape), du.reshape(shape), ddu.reshape(shape)


def intrinsic_tau(law: str, t: ArrayLike, T: float) -> Array:
    """tau of the intrinsic gap, ``G/Gdot`` etc. (s); negative while closing, 0 at ``t = T``.

    Not defined at ``t = 0`` (the intrinsic rate is 0 there): returns ``-inf``.
    """
    s = np.asarray(t, dtype=float) / T
    u, du, _ = intrinsic(law, s)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(du != 0.0, u * T / np.where(du != 0.0, du, 1.0), -np.inf)
    return tau


def coupled_gap(law: str, s: ArrayLike, k: ArrayLike, *, check: bool = True) -> tuple[Array, Array, Array]:
    """Normalised coupled gap ``g = x/x0`` and its derivatives ``dg/ds``, ``d2g/ds2``.

    Solves ``tau_x = k tau_intrinsic`` in closed form: ``g = u(s)^(1/k)`` where ``u`` is the
    normalised intrinsic gap. ``s`` (clipped to ``[0, 1]``) and ``k`` broadcast together.
    With ``check`` (default) a k outside the law's admissible range is a ``ValueError``;
    without it, values outside the range are computed as the formula gives (possibly inf).
    """
    law = _law(law)
    k_arr = np.asarray(k, dtype=float)
    if check:
        check_k(law, k_arr)
    s_arr = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    # the intrinsic part depends on s only: evaluate it before broadcasting against k
    u, du, ddu = (x.reshape(s_arr.shape) for x in _base(law, np.atleast_1d(s_arr).ravel()))
    n = 1.0 / k_arr
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        p1 = u ** (n - 1.0)  # the only power: g = u p1, u^(n-2) = p1 / u
        g = u * p1
        dg = (n * du) * p1
        pos = u > 0.0
        inv_u = np.where(pos, 1.0 / np.where(pos, u, 1.0), 0.0)
        if law == "tau-h":
            # g'' = n u^(n-1) [ (n-1) u'^2/u + u'' ], u'^2/u -> 0 at s = 1 (Eqs. 8-10)
            ddg = (n * p1) * ((n - 1.0) * (du * du * inv_u) + ddu)
        else:
            # g'' = n u^(n-2) [ (n-1) u'^2 + u u'' ]; u^(n-2) -> 0 at s = 1 when n > 2
            p2 = p1 * inv_u
            ddg = (n * p2) * ((n - 1.0) * (du * du) + u * ddu)
            if not np.all(pos):  # u = 0 (s = 1): the limit of u^(n-2)
                lim = np.where(n > 2.0, 0.0, np.where(n == 2.0, 1.0, np.inf))
                p2_end = np.broadcast_to(lim, ddg.shape)
                end = np.broadcast_to(~pos, ddg.shape)
                ddg = np.where(end, (n * p2_end) * ((n - 1.0) * (du * du) + u * ddu), ddg)
        shape = np.broadcast_shapes(g.shape, dg.shape, ddg.shape)
        g, dg, ddg = (np.array(np.broadcast_to(x, shape)) if x.shape != shape else x for x in (g, dg, ddg))
        # At s = 1 (u = 0) every admissible k already gives exact zeros (u' = u'' = 0 there and
        # the u^(n-2) limit is taken above); only k outside the range (check=False) can meet
        # 0 * inf, so only then are the ends forced to rest, where the limit exists.
        end = s_arr >= 1.0
        if not check and not np.all(K_RANGE[law].contains(k_arr)) and np.any(end):
            np.copyto(g, 0.0, where=end)
            np.copyto(dg, 0.0, where=end & (n > 1.0))
            np.copyto(ddg, 0.0, where=end & K_RANGE[law].contains(k_arr))
    return g, dg, ddg


def gap(law: str, t: ArrayLike, T: float, x0: ArrayLike, k: ArrayLike) -> tuple[Array, Array, Array]:
    """Physical gap ``x(t)``, rate ``xdot`` and acceleration ``xddot`` (m, m/s, m/s^2).

    ``t`` (s) in ``[0, T]``, ``x0 = X(T) - X(0)`` (m); ``t``, ``x0`` and ``k`` broadcast.
    """
    if T <= 0.0:
        raise ValueError(f"duration T must be > 0 s, got {T:g}")
    g, dg, ddg = coupled_gap(law, np.asarray(t, dtype=float) / T, k)
    x0 = np.asarray(x0, dtype=float)
    return x0 * g, x0 * dg / T, x0 * ddg / (T * T)


_PEAK_GRID = np.linspace(0.0, 1.0, 4097)
_ZOOM = np.linspace(0.0, 1.0, 65)
_PEAKS: dict[tuple[str, float], tuple[float, float]] = {}
"""Cache of exact peak factors per (law, k)."""


def _peaks(law: str, k: Array) -> Array:
    """Exact ``(max |dg/ds|, max |d2g/ds2|)`` ``(n, 2)`` for the coefficients ``k`` ``(n,)``.

    Dense grid (4097 points) for all k at once, then every grid maximum within half of the
    largest is zoomed on: 7 rounds of 65 points on the two grid steps around the best point
    so far (each round 32 x narrower: the maximiser to ~1e-14 in s).
    """
    out = np.empty((k.size, 2))
    _, dg, ddg = coupled_gap(law, _PEAK_GRID[None, :], k[:, None])  # (n, G)
    for col, f in ((0, dg), (1, ddg)):
        vals = np.abs(f)
        best = vals.max(axis=1)
        left = np.concatenate([vals[:, :1], vals[:, :-1]], axis=1)
        right = np.concatenate([vals[:, 1:], vals[:, -1:]], axis=1)
        rows, idx = np.nonzero((vals >= left) & (vals >= right) & (vals >= 0.5 * best[:, None]) & (vals > 0.0))
        lo = _PEAK_GRID[np.maximum(idx - 1, 0)]
        hi = _PEAK_GRID[np.minimum(idx + 1, _PEAK_GRID.size - 1)]
        kk = k[rows][:, None]
        pick = np.arange(rows.size)
        for _ in range(7):
            x = lo[:, None] + (hi - lo)[:, None] * _ZOOM[None, :]
            v = np.abs(coupled_gap(law, x, kk)[col + 1])
            j = np.argmax(v, axis=1)
            np.maximum.at(best, rows, v[pick, j])
            lo, hi = x[pick, np.maximum(j - 1, 0)], x[pick, np.minimum(j + 1, _ZOOM.size - 1)]
        out[:, col] = best
    return out


def peak_factors(law: str, k: ArrayLike) -> tuple[Array, Array]:
    """Exact ``max_s |dg/ds|`` and ``max_s |d2g/ds2|`` for each coupling coefficient.

    Peak per-axis speed is ``|x0| * pv / T`` (m/s) and peak acceleration
    ``|x0| * pa / T**2`` (m/s^2). Accurate to ~1e-12 relative (dense grid, then zoomed
    grids around its maxima, all k at once); cached per k.
    """
    law = _law(law)
    k_arr = np.asarray(k, dtype=float)
    check_k(law, k_arr)
    flat = k_arr.ravel()
    missing = np.unique([v for v in flat.tolist() if (law, v) not in _PEAKS])
    if missing.size:
        if len(_PEAKS) > 65536:
            _PEAKS.clear()
        for v, row in zip(missing.tolist(), _peaks(law, missing), strict=True):
            _PEAKS[(law, v)] = (float(row[0]), float(row[1]))
    out = np.array([_PEAKS[(law, v)] for v in flat.tolist()], dtype=float).reshape(-1, 2)
    return out[:, 0].reshape(k_arr.shape), out[:, 1].reshape(k_arr.shape)


def peak_factors_sampled(law: str, k: ArrayLike, samples: int = 513) -> tuple[Array, Array]:
    """Fast, vectorised approximation of :func:`peak_factors` (max over ``samples`` points).

    For optimisation loops (cost penalties): never above the true peak, and below it by at
    most 5e-4 relative for k >= 0.02 with the default 513 samples (plus 48 clustered at the
    end). Verification uses the exact :func:`peak_factors`.
    """
    k_arr = np.asarray(k, dtype=float)
    # uniform samples plus a geometric cluster at the end, where tau-G/J peaks sit for k -> 0.5
    s = np.concatenate([np.linspace(0.0, 1.0, samples), 1.0 - np.logspace(-2.5, -12, 48)])
    s = s.reshape((s.size,) + (1,) * k_arr.ndim)
    _, dg, ddg = coupled_gap(law, s, k_arr[None, ...])
    return np.max(np.abs(dg), axis=0), np.max(np.abs(ddg), axis=0)


def _length_nodes() -> tuple[Array, Array]:
    """Composite Gauss-Legendre nodes/weights on y in [0, 52], panels doubling in width."""
    edges = np.concatenate([[0.0], 0.025 * 2.0 ** np.arange(12)])  # 0, 0.025, ..., 51.2
    xg, wg = np.polynomial.legendre.leggauss(10)
    a, b = edges[:-1, None], edges[1:, None]
    y = (0.5 * (b - a) * xg[None, :] + 0.5 * (a + b)).ravel()
    w = (0.5 * (b - a) * wg[None, :]).ravel()
    return y, w


_LEN_Y, _LEN_W = _length_nodes()


def path_length(delta: ArrayLike, k: ArrayLike) -> Array:
    """Length (m) of the 3D path of a coupled segment; independent of the law and duration.

    All laws trace the same curve for the same k (Eq. 12): with the normalised intrinsic
    gap ``g`` as parameter, axis ``i`` is at ``goal_i - delta_i g^(1/k_i)``. Substituting
    ``g = exp(-y)`` makes the integrand ``|(delta_i n_i e^(-n_i y))_i|`` analytic; it is
    integrated by composite Gauss-Legendre on panels that double in width (the fast terms
    live near y = 0, the slow ones far out), 120 nodes in all.

    ``delta`` = goal - start, shape ``(..., 3)``; ``k`` shape ``(..., 3)`` (broadcast).
    Relative accuracy better than 1e-8 for k in [0.01, 1].
    """
    d = np.asarray(delta, dtype=float)
    kk = np.asarray(k, dtype=float)
    d, kk = np.broadcast_arrays(d, kk)
    n = 1.0 / kk
    c = (d * n) ** 2  # |axis rate|^2 = (d n)^2 e^(-2 n y): one exp per axis and node
    sq = np.zeros(d.shape[:-1] + _LEN_Y.shape)
    term = np.empty_like(sq)
    for ax in range(3):  # in place: the same operations, no temporaries
        np.multiply.outer(-2.0 * n[..., ax], _LEN_Y, out=term)
        np.exp(term, out=term)
        term *= c[..., ax, None]
        sq += term
    return np.sqrt(sq, out=sq) @ _LEN_W
