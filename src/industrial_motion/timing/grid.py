"""The grid of a time parameterization: every limit of every grid interval as linear rows in
``(u, x) = (s̈, ṡ²)``, their reduction to bounds on ``u`` (the maximum velocity curve), and the
verification of a solution inside each interval (peaks located by parabola fits).

On interval ``i`` of the grid ``s_0 < ... < s_N`` the path acceleration ``u_i`` is constant, so
``x(s) = x_i + 2 τ Δ_i u_i`` is linear in ``s``; the rows of each constraint are imposed at both
ends and the middle of the interval (TOPP-RA imposes them only at the start, the source of its
overshoot, toppra issue 150). The passes that solve on these rows are in
:mod:`industrial_motion.timing.topp`.
"""
from dataclasses import dataclass
from typing import Optional

import numpy as np

from industrial_motion.errors import TimingError
from industrial_motion.timing.short_axis import max_along

#: Waypoint count (as a fraction of the grid interval count) from which the waypoints are the grid.
DENSE_WAYPOINT_FRACTION = 1.0 / 3.0
#: Points τ of each grid interval (fractions of its length) where every limit is imposed exactly.
COLLOCATION_POINTS = (0.0, 0.5, 1.0)
#: Interior points per interval at which the solution is verified after each solve (dimensionless).
VERIFY_POINTS = 3
#: Limits whose sampled ratio exceeds this get their peak located by parabola fits (dimensionless).
REFINE_THRESHOLD = 0.98
#: Half-widths (fractions of an interval) of the local parabola fits that refine each limit's peak.
VERTEX_REFINE_STEPS = (0.1, 0.02)
#: Uniform points per interval scanned for the peak of every near-binding limit before refining it.
PEAK_SCAN_POINTS = 11
#: A path speed below this fraction of the fastest one counts as rest when an interval is checked for
#: rest at both of its ends (dimensionless; see :func:`stranded_interval`).
STRANDED_SPEED_RTOL = 1e-6
#: Rows whose u coefficient is below this are treated as bounds on x alone (dimensionless, s² units).
PIVOT_EPS = 1e-12
#: Second differences of a sampled ratio below this are a degenerate parabola (dimensionless ratios).
PARABOLA_CURVATURE_EPS = 1e-15
#: Guard against floating-point drift when counting grid intervals per waypoint interval (in intervals).
GRID_COUNT_EPS = 1e-9


class UnreachableSpeed(TimingError):
    """A requested start or end speed is beyond what the path allows within the limits
    (for instance, asked to pass at speed where the limits force a stop)."""


class BoundaryStateOffPath(TimingError):
    """A requested start / end velocity or acceleration is not along the path."""


def make_grid(knots, intervals):
    """Grid of the path parameter containing every knot, with about ``intervals`` intervals of
    near-uniform length (each knot interval is split into equal parts).

    Waypoints that are already dense (at least ``DENSE_WAYPOINT_FRACTION`` × ``intervals`` of them,
    the IK waypoints of a LIN / CIRC) are the grid themselves; only intervals longer than twice
    their mean length are split.

    Returns
    -------
    grid : (N + 1,) array, rad
    knot_index : (K,) int array — position of each knot in the grid
    """
    lengths = np.diff(knots)
    target = max(int(intervals), 1)
    if lengths.shape[0] >= DENSE_WAYPOINT_FRACTION * target:
        target = lengths.shape[0]
    h = knots[-1] / target
    parts = np.maximum(1, np.floor(lengths / h + GRID_COUNT_EPS).astype(int))
    knot_index = np.concatenate([[0], np.cumsum(parts)])
    starts = np.repeat(knots[:-1], parts)
    local = (np.arange(knot_index[-1]) - np.repeat(knot_index[:-1], parts)) / np.repeat(parts, parts)
    grid = np.concatenate([starts + local * np.repeat(lengths, parts), knots[-1:]])
    return grid, knot_index


@dataclass
class IntervalRows:
    """Bounds of ``u_i`` as functions of ``x_i`` on every interval: ``u ≥ alpha - beta_lo x`` and
    ``u ≤ gamma - beta_up x`` ((N, R) each, ∓inf where a row gives no such bound), plus a direct
    cap ``x_cap`` ((N,)) on ``x_i`` (the maximum velocity curve of the interval)."""

    alpha: np.ndarray
    beta_lo: np.ndarray
    gamma: np.ndarray
    beta_up: np.ndarray
    x_cap: np.ndarray


def _stack_rows(path, constraints, s):
    """All rows at points ``s`` ((P,)) as (a, b, lower, upper), each (P, r + 1): the second-order rows
    of every constraint, then one row ``0·u + 1·x ≤ bound`` with the combined first-order bound."""
    bound = np.full(s.shape[0], np.inf)
    a_list, b_list, lo_list, hi_list = [], [], [], []
    path = PathAt(path)
    for c in constraints:
        bound = np.minimum(bound, c.speed_bound(path, s))
        r = c.rows(path, s)
        if r is not None:
            a_list.append(r.a)
            b_list.append(r.b)
            lo_list.append(r.lower)
            hi_list.append(r.upper)
    a_list.append(np.zeros((s.shape[0], 1)))
    b_list.append(np.ones((s.shape[0], 1)))
    lo_list.append(np.full((s.shape[0], 1), -np.inf))
    hi_list.append(bound[:, None])
    return (np.concatenate(a_list, axis=1), np.concatenate(b_list, axis=1),
            np.concatenate(lo_list, axis=1), np.concatenate(hi_list, axis=1))


#: Kinds of interval rows: how a tightening scale λ applies to their limits.
_ROW_ACCELERATION, _ROW_SPEED, _ROW_FIXED = 0, 1, 2


class IntervalProblem:
    """Every limit of every grid interval as rows ``LO ≤ A u_i + B x_i ≤ HI``.

    Each row of each constraint is imposed at the points ``τ`` of ``COLLOCATION_POINTS`` (both ends
    and the middle) of interval i, where ``x(s_τ) = x_i + 2 τ Δ_i u_i``, so it reads
    ``(a(s_τ) + 2 τ Δ_i b(s_τ)) u_i + b(s_τ) x_i``; one more row keeps ``x_{i+1} ≥ 0``.
    A tightening scale λ_i multiplies the acceleration-type limits of interval i and λ_i² its speed
    bound; :meth:`bounds` recomputes only the intervals whose scale changed.
    """

    def __init__(self, path, constraints, grid):
        delta = np.diff(grid)
        self.delta = delta
        n_int = delta.shape[0]
        blocks = []
        kinds = []
        for tau in COLLOCATION_POINTS:
            s_tau = grid[:-1] if tau == 0.0 else grid[1:] if tau == 1.0 else grid[:-1] + tau * delta
            a, b, lo, hi = _stack_rows(path, constraints, s_tau)
            blocks.append((a + (2.0 * tau * delta)[:, None] * b, b, lo, hi))
            kinds.extend([_ROW_ACCELERATION] * (a.shape[1] - 1) + [_ROW_SPEED])
        blocks.append((2.0 * delta[:, None], np.ones((n_int, 1)), np.zeros((n_int, 1)),
                       np.full((n_int, 1), np.inf)))
        kinds.append(_ROW_FIXED)
        self.A, self.B, self.LO, self.HI = (np.concatenate([blk[k] for blk in blocks], axis=1)
                                            for k in range(4))
        self.kinds = np.array(kinds)
        self._scale = None
        self._rows = None

    def bounds(self, scale):
        """:class:`IntervalRows` for tightening scales ``scale`` ((N,))."""
        if self._rows is None:
            idx = slice(None)
        else:
            changed = np.nonzero(scale != self._scale)[0]
            if changed.size == 0:
                return self._rows
            idx = changed
        sc = scale[idx][:, None]
        col = np.where(self.kinds == _ROW_ACCELERATION, sc, np.where(self.kinds == _ROW_SPEED, sc * sc, 1.0))
        part = _rows_to_bounds(self.A[idx], self.B[idx], self.LO[idx] * col, self.HI[idx] * col)
        if self._rows is None:
            self._rows = part
        else:
            for name in ("alpha", "beta_lo", "gamma", "beta_up", "x_cap"):
                getattr(self._rows, name)[idx] = getattr(part, name)
        self._scale = scale.copy()
        return self._rows


def _rows_to_bounds(A, B, LO, HI):
    """Turn rows ``LO ≤ A u + B x ≤ HI`` ((N, R), ``LO ≤ 0 ≤ HI``) into u-bounds linear in x and a
    cap on x: Fourier-Motzkin elimination of u (every pair lower-bound ≤ upper-bound) gives the
    largest x for which some u is feasible (the maximum velocity curve, MVC)."""
    pos = A > PIVOT_EPS
    neg = A < -PIVOT_EPS
    piv = pos | neg
    A_safe = np.where(piv, A, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        beta = np.where(piv, B / A_safe, 0.0)
        alpha = np.where(pos, LO / A_safe, np.where(neg, HI / A_safe, -np.inf))
        gamma = np.where(pos, HI / A_safe, np.where(neg, LO / A_safe, np.inf))
        # rows without u: B x within [LO, HI]
        cap_rows = np.where(~piv & (B > PIVOT_EPS), HI / np.where(B > PIVOT_EPS, B, 1.0),
                            np.where(~piv & (B < -PIVOT_EPS), LO / np.where(B < -PIVOT_EPS, B, 1.0), np.inf))
    x_cap = np.min(cap_rows, axis=1)
    finite_lo = np.isfinite(alpha)
    finite_up = np.isfinite(gamma)
    lo_cols = np.nonzero(finite_lo.any(axis=0))[0]
    up_cols = np.nonzero(finite_up.any(axis=0))[0]
    # pairs (lower k, upper l): alpha_k - beta_k x ≤ gamma_l - beta_l x; an infinite bound makes the gap +inf
    # (alpha < +inf, gamma > -inf), so only the slope selects the pairs that cap x
    beta_l, beta_u = beta[:, lo_cols], beta[:, up_cols]
    slope = beta_u[:, None, :] - beta_l[:, :, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        pair_cap = (gamma[:, up_cols][:, None, :] - alpha[:, lo_cols][:, :, None]) / slope
    pair_cap[slope <= PIVOT_EPS] = np.inf
    if pair_cap.size:
        x_cap = np.minimum(x_cap, pair_cap.reshape(pair_cap.shape[0], -1).min(axis=1))
    return IntervalRows(alpha, np.where(finite_lo, beta, 0.0), gamma, np.where(finite_up, beta, 0.0),
                         np.maximum(x_cap, 0.0))


def flat_rows(mask, *arrays):
    """Entries of ``arrays`` ((N, R)) where ``mask`` holds, as flat Python lists grouped by interval,
    and the (N + 1,) offsets of each interval's group (fast scalar loops over few rows)."""
    offsets = np.concatenate([[0], np.cumsum(mask.sum(axis=1))]).tolist()
    return offsets, [arr[mask].tolist() for arr in arrays]


def envelope_mask(at_start, at_end, usable):
    """Rows (N, R) that may be the minimum of a family of lines over an interval, given each line's
    value at both ends of it: a line nowhere below the line that is lowest at the start, or nowhere
    below the line that is lowest at the end, can never be the minimum and is dropped (the
    lowest lines themselves are kept). The scalar passes then loop over the few rows that can bind."""
    v0 = np.where(usable, at_start, np.inf)
    v1 = np.where(usable, at_end, np.inf)
    rows = np.arange(v0.shape[0])
    c0 = np.argmin(v0, axis=1)
    c1 = np.argmin(v1, axis=1)
    cols = np.arange(v0.shape[1])[None, :]
    by0 = (v0 >= v0[rows, c0][:, None]) & (v1 >= v1[rows, c0][:, None]) & (cols != c0[:, None])
    by1 = (v0 >= v0[rows, c1][:, None]) & (v1 >= v1[rows, c1][:, None]) & (cols != c1[:, None])
    return usable & np.isfinite(v0) & ~by0 & ~by1


class PathAt:
    """The path with its derivatives at the most recent array of points cached, so several
    constraints evaluated at the same points share one spline evaluation."""

    def __init__(self, path):
        self.base = path
        self.knots = path.knots
        self.length = path.length
        self._s = None
        self._cache = {}

    def __call__(self, s, order=0):
        if s is not self._s:
            self._s = s
            self._cache = {}
        if order not in self._cache:
            self._cache[order] = self.base(s, order)
        return self._cache[order]


def _interval_points(grid, x, u, idx, tau):
    """Path points ``s``, ``x(s)`` and ``u`` (each (P,)) at fractions ``tau`` of intervals ``idx``."""
    start, delta = grid[idx], grid[idx + 1] - grid[idx]
    return start + tau * delta, np.maximum(x[idx] + 2.0 * tau * delta * u[idx], 0.0), u[idx]


def _row_ratios(a, b, lower, upper, us, xs):
    """|value| / limit of second-order rows ``lower ≤ a u + b x ≤ upper`` ((P, r) or (P,) arrays) at ``(u, x)``
    ((P, 1) or (P,) each)."""
    val = a * us + b * xs
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(val > 0, val / upper, np.where(val < 0, val / lower, 0.0))


def _point_ratios(path, constraints, grid, x, u, idx, tau, layout=None):
    """Ratios |value| / limit of every limit at points ``tau`` ((P,) fractions) of intervals
    ``idx`` ((P,)): the second-order rows and, as speed ratios ``sqrt(c_k(s) x(s))``, the
    first-order terms. Returns a (P, r + m) array; ``layout`` (a list), if given, receives
    ``(constraint, is_rows, first column, column count)`` of every block (for :func:`_column_ratios`)."""
    s, xs, us = _interval_points(grid, x, u, idx, tau)
    cached = PathAt(path)
    parts = []
    first = 0
    for c in constraints:
        for is_rows, block in ((True, c.rows(cached, s)), (False, c.speed_terms(cached, s))):
            if block is None:
                continue
            parts.append(_row_ratios(block.a, block.b, block.lower, block.upper, us[:, None], xs[:, None])
                         if is_rows else np.sqrt(block * xs[:, None]))
            if layout is not None:
                layout.append((c, is_rows, first, parts[-1].shape[1]))
            first += parts[-1].shape[1]
    return np.concatenate(parts, axis=1) if parts else np.zeros((s.shape[0], 0))


def _column_ratios(path, layout, grid, x, u, idx, tau, column):
    """The ratio of limit ``column[p]`` only at point p ((P,) arrays as :func:`_point_ratios`, columns in its
    ``layout``): each constraint is evaluated at the points whose limit is one of its own. Returns (P,)."""
    s, xs, us = _interval_points(grid, x, u, idx, tau)
    out = np.zeros(s.shape[0])
    for c, is_rows, first, count in layout:
        sel = np.nonzero((column >= first) & (column < first + count))[0]
        if sel.size == 0:
            continue
        pick = (np.arange(sel.size), column[sel] - first)
        if is_rows:
            r = c.rows(PathAt(path), s[sel])
            out[sel] = _row_ratios(r.a[pick], r.b[pick], r.lower[pick], r.upper[pick], us[sel], xs[sel])
        else:
            out[sel] = np.sqrt(c.speed_terms(PathAt(path), s[sel])[pick] * xs[sel])
    return out


def interval_ratio(path, constraints, grid, x, u, intervals=None):
    """Worst ratio of constraint value to limit inside every interval, and the tightening target.

    Checked at ``VERIFY_POINTS`` uniform interior points and, for every limit that comes within
    ``REFINE_THRESHOLD`` of its bound, at the vertex of the parabola through its ratios at
    τ = 0, ½, 1 and, where that parabola has no maximum inside, at the best of ``PEAK_SCAN_POINTS``
    uniform points, each refined by local parabola fits of half-widths ``VERTEX_REFINE_STEPS``: on a cubic
    path spline inside one spline piece, ``q'(s) u + q''(s) x(s)`` is exactly quadratic in τ, so the
    first vertex is its maximum; the speed ratios ``|q'_j(s)| sqrt(x(s)) / v_j`` are smooth, and
    the refinement lands on their peak.

    Returns
    -------
    (N, 2) array (or (I, 2) for the interval indices ``intervals``): column 0 the worst ratio
    ``p``; column 1, over the limits with ``p > 1``, the smallest ``c / p`` where ``c`` is the
    limit's largest ratio at the collocation points (τ = 0, ½, 1), 1 where no limit is exceeded: the
    scale at which the collocation rows bind where the peak would, for limits that peak between them.
    """
    chosen = np.arange(grid.shape[0] - 1) if intervals is None else np.asarray(intervals)
    n_int = chosen.shape[0]
    base_tau = np.concatenate([[0.0, 0.5, 1.0], np.arange(1, VERIFY_POINTS + 1) / (VERIFY_POINTS + 1.0)])
    points = base_tau.shape[0]
    layout = []
    ratios = _point_ratios(path, constraints, grid, x, u, np.repeat(chosen, points),
                           np.tile(base_tau, n_int), layout).reshape(n_int, points, -1)
    peaks = max_along(ratios, axis=1)  # (N, K): worst ratio of every limit
    near = peaks > REFINE_THRESHOLD  # limits worth locating the peak of
    interval, limit = np.nonzero(near)
    if interval.size:
        np.maximum.at(peaks, (interval, limit), _refined_peaks(path, layout, grid, x, u, chosen, interval, limit,
                                                                  ratios[interval, :3, limit]))
    out = np.ones((n_int, 2))
    out[:, 0] = peaks.max(axis=1, initial=0.0)
    over = peaks > 1.0
    if over.any():
        with np.errstate(invalid="ignore", divide="ignore"):
            target = np.where(over, max_along(ratios[:, :3, :], axis=1) / np.where(over, peaks, 1.0), 1.0)
        out[:, 1] = target.min(axis=1)
    return out


def _refined_peaks(path, layout, grid, x, u, chosen, interval, limit, f):
    """Peak ratio of each (interval, limit) pair (flat (M,) arrays) from its ratios ``f`` (M, 3) at
    τ = 0, ½, 1: parabola vertex, a finer scan where the parabola has no maximum inside, and local
    parabola refinements (see :func:`interval_ratio`); ``layout`` the constraints' columns
    (:func:`_point_ratios`), each evaluated only where its own limits are refined."""
    vertex = _parabola_vertex(f[:, 0], f[:, 1], f[:, 2], np.zeros(interval.shape[0]), 0.5)
    peak = np.zeros(interval.shape[0])
    # a speed ratio binding at both ends of an interval can dip between them and peak near one end:
    # where the parabola has no maximum inside, also refine from the best of a finer scan
    dip = np.nonzero(f[:, 0] - 2.0 * f[:, 1] + f[:, 2] >= 0.0)[0]
    if dip.size:
        scan = np.linspace(0.0, 1.0, PEAK_SCAN_POINTS)
        k = scan.shape[0]
        vals = _column_ratios(path, layout, grid, x, u, np.repeat(chosen[interval[dip]], k),
                              np.tile(scan, dip.shape[0]), np.repeat(limit[dip], k)).reshape(-1, k)
        peak = np.concatenate([peak, max_along(vals, axis=1)])
        interval = np.concatenate([interval, interval[dip]])
        limit = np.concatenate([limit, limit[dip]])
        vertex = np.concatenate([vertex, scan[np.argmax(vals, axis=1)]])
    for h in VERTEX_REFINE_STEPS + (None,):
        if h is None:
            taus = vertex[:, None]
        else:
            lo = np.clip(vertex - h, 0.0, 1.0 - 2.0 * h)
            taus = lo[:, None] + h * np.arange(3)[None, :]
        k = taus.shape[1]
        vals = _column_ratios(path, layout, grid, x, u, np.repeat(chosen[interval], k), taus.ravel(),
                              np.repeat(limit, k)).reshape(-1, k)
        peak = np.maximum(peak, max_along(vals, axis=1))
        if h is not None:
            vertex = _parabola_vertex(vals[:, 0], vals[:, 1], vals[:, 2], lo, h)
    m = f.shape[0]
    if peak.shape[0] > m:  # fold the scanned duplicates back onto their pairs
        extra = peak[m:]
        peak = peak[:m]
        peak[dip] = np.maximum(peak[dip], extra)
    return peak


def _parabola_vertex(f0, f1, f2, start, h):
    """Abscissa of the extremum of the parabola through (start, f0), (start + h, f1), (start + 2h, f2),
    clipped to [start, start + 2h] (the middle point where the parabola degenerates)."""
    curv = f0 - 2.0 * f1 + f2
    with np.errstate(invalid="ignore", divide="ignore"):
        offset = np.where(np.abs(curv) > PARABOLA_CURVATURE_EPS, 0.5 * (f0 - f2) / np.where(curv == 0, 1.0, curv), 0.0)
    offset = np.clip(np.nan_to_num(offset, nan=0.0), -1.0, 1.0)
    return start + h * (1.0 + offset)


@dataclass(frozen=True)
class GridSolution:
    """The TOPP solution on the grid: ``ṡ² = x`` at grid points, ``s̈ = u`` on intervals.

    Attributes
    ----------
    grid : (N + 1,) array, rad (path parameter)
    x : (N + 1,) array, rad²/s²
    u : (N,) array, rad/s²
    times : (N + 1,) array, s, time at each grid point (from ``t0``)
    rounds : int, solve → verify → tighten rounds used
    scale : (N,) array — tightening factor of each interval's limits (1 = the limits themselves)
    """

    grid: np.ndarray
    x: np.ndarray
    u: np.ndarray
    times: np.ndarray
    rounds: int
    scale: Optional[np.ndarray] = None


def stranded_interval(x):
    """First grid interval whose path speed is zero at both ends, or None.

    "Zero" is below ``STRANDED_SPEED_RTOL`` of the fastest path speed of ``x`` ((N+1,), rad²/s²): a
    pass that lands a rounding error above rest (ṡ² ~ 1e-15) on an interval that must then end at
    rest would otherwise take ~1e7 s to cross it. Such an interval is a property of the grid (the
    motion stopped one interval early), not of the path: the solver refines the grid."""
    sd = np.sqrt(np.maximum(x, 0.0))
    tiny = STRANDED_SPEED_RTOL * float(sd.max(initial=0.0))
    stuck = np.nonzero((sd[:-1] <= tiny) & (sd[1:] <= tiny))[0]
    return int(stuck[0]) if stuck.size else None


def times_from(grid, x, t0=0.0):
    """Times (N+1,) s at the grid points for squared path speeds ``x`` (constant path acceleration
    per interval: Δt = 2Δs / (ṡ_i + ṡ_{i+1})).

    Raises UnreachableSpeed where an interval is stranded (:func:`stranded_interval`)."""
    i = stranded_interval(x)
    if i is not None:
        raise UnreachableSpeed(f"the path speed is zero on both ends of grid interval {i} "
                               f"(s = {grid[i]:.6g} rad): the path cannot be traversed")
    sd = np.sqrt(np.maximum(x, 0.0))
    return t0 + np.concatenate([[0.0], np.cumsum(2.0 * np.diff(grid) / (sd[:-1] + sd[1:]))])


def point_speed_cap(path, constraints, s):
    """Largest x at path points ``s`` for which some u satisfies every row there (the MVC)."""
    a, b, lo, hi = _stack_rows(path, constraints, s)
    return float(_rows_to_bounds(a, b, lo, hi).x_cap[0])
