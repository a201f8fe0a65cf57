"""Time-optimal time parameterization of a joint path under joint and Cartesian limits (paper §III.C).

The geometric path is a C2 cubic spline ``q(s)`` through the joint waypoints, parameterised by the
joint-space arc length ``s`` (rad, Euclidean over the joints) — :class:`GeometricPath`. A timing is a
function ``s(t)``; with ``x = ṡ²`` and ``u = s̈`` every limit of this module is linear in ``(u, x)``
(the TOPP-RA formulation of Pham & Pham 2018, and toppra's separation of constraints from the
algorithm):

* joint velocity   ``q'_j(s)² x ≤ v_j²``                          (:class:`JointVelocityConstraint`)
* joint accel.     ``-a_j ≤ q'_j(s) u + q''_j(s) x ≤ a_j``        (:class:`JointAccelerationConstraint`)
* TCP speed, rotation speed and TCP path acceleration along a LIN / CIRC
  (:class:`CartesianConstraint`).

Algorithm (:func:`solve_fastest`, called by
:func:`~industrial_motion.timing.parameterize.time_parameterize`): the path is cut into a grid ``s_0 < ... < s_N`` containing
every waypoint; on each interval ``u`` is constant, so ``x`` is linear in ``s`` and ``s(t)`` is
piecewise constant acceleration. A backward pass computes, for every grid point, the largest ``x``
from which the end state is still reachable within the limits (the controllable set); a forward
pass then takes the largest feasible ``u`` at every step (bang-bang, time-optimal for the grid).
No LP solver is needed: each step is a 2-variable LP solved in closed form over a handful of rows.

Why the sampled trajectory stays within limits: the continuous trajectory this module
returns is the TOPP solution itself on the C2 path, ``q(s(t))`` with
``q̇ = q'(s) ṡ`` and ``q̈ = q'(s) s̈ + q''(s) ṡ²`` (:class:`PathTrajectory`), not a re-interpolation
of timed waypoints, so nothing between waypoints can overshoot. Inside interval ``i`` the limits
are linear in ``(u_i, x_i)`` at every point ``s_i + τ Δ_i`` (since ``x(s) = x_i + 2 τ Δ_i u_i``);
the solver imposes them at both ends and the middle of every interval (TOPP-RA imposes them only
at the start, the source of its overshoot, toppra issue 150), then locates the peak of every
near-binding limit inside every interval (exactly for the acceleration rows, which are quadratic
in τ on a cubic spline piece; by refined parabola fits for the speed rows) and tightens the limits
of the intervals that exceed them before solving again (warm-started: only changed intervals are
recomputed). Limits hold on the continuous trajectory to ``VERIFY_RTOL``, far inside the 1e-6 of
the sampled check. The
price is that the joint acceleration steps at grid points (as toppra's ParametrizeConstAccel):
the trajectory is C1 in joint space, with bounded acceleration. Re-interpolating its timed
waypoints (``TimedPath.waypoints``) with quintic segments does overshoot the acceleration limit
between waypoints (measured in test/bench/timing_bench.py); a consumer that needs a waypoint
message samples :meth:`TimedPath.sampled_waypoints` at its servo period instead.

A stop (:func:`stop_along_path`) brakes maximally on the same grid with the same tightened limits,
which keeps it inside the controllable sets of the motion it stops, so it is always feasible.
"""
import numpy as np

from industrial_motion.errors import TimingError
from industrial_motion.timing.grid import (PIVOT_EPS, GridSolution, IntervalProblem, UnreachableSpeed, envelope_mask,
                                           flat_rows, interval_ratio, point_speed_cap, stranded_interval,
                                           times_from)
from industrial_motion.timing.short_axis import max_along
from industrial_motion.timing.trajectory import LIMIT_CHECK_RTOL

#: Exponent of the tightening step: scale ← scale / ratio**TIGHTEN_EXPONENT (dimensionless).
TIGHTEN_EXPONENT = 3.0
#: Smallest factor by which one round tightens an interval (a limit that vanishes at the collocation
#: points would otherwise drive its interval's limits to zero).
TIGHTEN_FLOOR = 0.5
#: Times the grid is halved and the solve tried again when it fails on a grid.
GRID_REFINEMENTS = 2
#: Maximum number of solve → verify → tighten rounds.
MAX_TIGHTEN_ROUNDS = 12
#: Relative excess over a limit accepted by the verification (round-off level, far below the 1e-6
#: of the sampled check).
VERIFY_RTOL = 1e-10
#: Relative margin kept below each limit when an interval is tightened (dimensionless).
TIGHTEN_MARGIN = 1e-9
#: Relative tolerance on a requested boundary speed above the largest feasible one.
SPEED_RTOL = 1e-9
#: Largest ṡ² considered when discarding rows that cannot bind, rad²/s² (a path speed of 1e6 rad/s).
ENVELOPE_X_MAX = 1e12
#: A braking pass has stopped when ṡ² falls below this fraction of its start value.
STOP_SPEED_EPS = 1e-10
#: Relative tolerance on a requested start path acceleration outside its feasible range (dimensionless).
ACCELERATION_RTOL = 1e-9
#: A forward pass ending within this fraction of the requested end ṡ² (or of the ṡ² one grid point
#: before, whichever is larger) ends exactly on it (dimensionless).
END_SPEED_SNAP_RTOL = 1e-6


def _backward_pass(rows, delta, x_end, x_end_cap, previous=None, changed_upto=None):
    """Upper (and lower) bounds of the controllable sets: the x at each grid point from which the
    end state ``x_end`` is reachable. Returns (K_hi (N+1,), K_lo (N+1,)).

    Step (TOPP-RA's one-step set): ``K_i = max x ≤ x_cap_i`` such that the most braking u,
    ``max_k(alpha_k - beta_k x)``, still reaches ``x + 2Δ u ≤ K_{i+1}``; each lower row gives
    ``(1 - 2Δβ_k) x ≤ K_{i+1} - 2Δα_k``.

    Every ``K_i`` but the first is also capped at :func:`_monotone_reach_caps`: beyond it the largest
    reachable ``x_{i+1}`` decreases as ``x_i`` grows, the greedy forward pass is no longer
    time-optimal, and at the cap of the interval (``x_{i+1} ≥ 0`` binding) it ends the interval at
    rest, which strands the motion when the next interval must end at rest as well. The cap is not
    applied where the map decreases from ``x_i = 0`` on (it would force a stop at ``s_i``), nor to
    ``K_0``, the true controllable bound against which a requested start speed is judged.

    With ``previous`` (the K_hi of an earlier solve) and ``changed_upto`` (one past the last
    interval whose rows changed since), the sets after ``changed_upto`` are reused."""
    n_int = delta.shape[0]
    stop = n_int if previous is None or x_end > 0.0 else min(int(changed_upto), n_int)
    mono_offsets, (mono_p, mono_r0, mono_ic) = _monotone_reach_caps(rows, delta, stop)
    offsets, (d_flat, ic_flat) = _braking_rows(rows, delta, stop, min(x_end, x_end_cap))
    x_cap = rows.x_cap.tolist()
    if stop < n_int:
        k_hi = previous.tolist()
    else:
        k_hi = [0.0] * (n_int + 1)
        k_hi[n_int] = min(x_end, x_end_cap)
    k = k_hi[stop]
    for i in range(stop - 1, -1, -1):
        best = x_cap[i]
        for j in range(offsets[i], offsets[i + 1]):
            v = (k + d_flat[j]) * ic_flat[j]
            if v < best:
                best = v
        if i > 0 and mono_offsets[i] < mono_offsets[i + 1]:
            # x_i ≤ min over decreasing rows of the largest x at which that row still lets x_{i+1}
            # reach K_{i+1} or some nondecreasing row binds first
            mono = np.inf
            for j in range(mono_offsets[i], mono_offsets[i + 1]):
                v = max(mono_p[j], (mono_r0[j] - k) * mono_ic[j])
                if v < mono:
                    mono = v
            if 0.0 < mono < best:
                # (where the map decreases from rest, mono ≤ 0, capping would force a stop at s_i)
                best = mono
        k = best
        k_hi[i] = k
    k_hi = np.array(k_hi)
    if x_end > 0.0:
        k_lo = _lower_controllable_bounds(rows, delta, x_end, k_hi)  # may lower k_hi
    else:
        k_lo = np.zeros(n_int + 1)
    return k_hi, k_lo


def _braking_rows(rows, delta, stop, k_end):
    """The lower rows of intervals ``< stop`` that can bind the backward pass, as flat lists.

    Row k of interval i bounds ``x ≤ (K_{i+1} + d_k) / c_k`` with ``c_k = 1 - 2Δβ_k`` and
    ``d_k = -2Δα_k``; rows with ``c_k ≤ PIVOT_EPS`` give lower bounds on x that are ≤ 0 (α ≤ 0): no
    constraint.  Rows that no ``K_{i+1}`` in ``[0, min(x_cap_{i+1}, ENVELOPE_X_MAX)]`` lets bind are
    dropped (:func:`~industrial_motion.timing.grid.envelope_mask`); ``k_end`` (rad²/s²) is the
    capped end ṡ² that bounds ``K_N``.

    Returns offsets (stop + 1,) (rows of interval i at ``offsets[i]:offsets[i+1]``) and the flat
    lists (d_k, 1 / c_k).
    """
    two_delta = 2.0 * delta[:stop]
    c = 1.0 - two_delta[:, None] * rows.beta_lo[:stop]
    alpha = rows.alpha[:stop]
    ok = np.isfinite(alpha) & (c > PIVOT_EPS)
    with np.errstate(invalid="ignore", divide="ignore"):
        ic = 1.0 / c
        d = -two_delta[:, None] * alpha
    k_next_max = np.minimum(np.append(rows.x_cap[1:], k_end)[:stop], ENVELOPE_X_MAX)
    with np.errstate(invalid="ignore"):
        keep = envelope_mask(d * ic, (k_next_max[:, None] + d) * ic, ok)
    return flat_rows(keep, d, ic)


def _lower_controllable_bounds(rows, delta, x_end, k_hi):
    """Lower bounds K_lo (N+1,) of the controllable sets for an end ṡ² ``x_end`` > 0 (rad²/s²).

    From the upper rows: ``x + 2Δ(γ - βx) ≥ K_lo_{i+1}``, i.e. ``(1 - 2Δβ) x ≥ K_lo_{i+1} - 2Δγ``;
    a row with ``1 - 2Δβ < 0`` bounds x from above instead and lowers ``k_hi`` (modified in place).
    The pass stops at the first grid point whose lower bound is 0.
    """
    n_int = delta.shape[0]
    two_delta = 2.0 * delta
    k_lo = np.zeros(n_int + 1)
    k_lo[n_int] = x_end
    for i in range(n_int - 1, -1, -1):
        need = np.isfinite(rows.gamma[i])
        cu = 1.0 - two_delta[i] * rows.beta_up[i][need]
        rhs = k_lo[i + 1] - two_delta[i] * rows.gamma[i][need]
        lo = 0.0
        for cc, rr in zip(cu.tolist(), rhs.tolist()):
            if cc > PIVOT_EPS:
                lo = max(lo, rr / cc)
            elif cc < -PIVOT_EPS:
                k_hi[i] = min(k_hi[i], rr / cc)
            elif rr > 0.0:
                lo = np.inf
        k_lo[i] = lo
        if lo <= 0.0:
            break
    return k_lo


def _monotone_reach_caps(rows, delta, stop):
    """Where the largest reachable ``x_{i+1}`` stops growing with ``x_i``, for intervals ``< stop``.

    From ``x_i`` the greedy forward pass reaches ``x_{i+1} = min(K_{i+1}, min_l r_l(x_i))`` with
    ``r_l(x) = c_l x + 2Δγ_l``, ``c_l = 1 - 2Δβ_l``, one line per upper row ``u ≤ γ_l - β_l x``.
    This concave map grows with ``x`` (TOPP-RA's premise for the optimality of the greedy pass) as
    long as no decreasing line (``c_d < 0``: a speed row inside the interval, an acceleration row
    where the path is near a reversal, ``|q'| ≪ |q''| Δ``) lies below the others; the speed rows at
    τ = ½ always decrease (``c = -1``). Line ``d`` is not below them for
    ``x ≤ max(P_d, (2Δγ_d - K_{i+1}) / -c_d)`` with ``P_d = max_e (2Δγ_d - 2Δγ_e) / (c_e - c_d)``
    over the nondecreasing lines ``e``; the backward pass takes the minimum over ``d`` once
    ``K_{i+1}`` is known.

    Returns
    -------
    offsets : list of int, (stop + 1,) — decreasing rows of interval i at ``offsets[i]:offsets[i+1]``
    (P_d, 2Δγ_d, 1 / -c_d) : three flat lists over those rows
    """
    two_delta = 2.0 * delta[:stop, None]
    gamma = rows.gamma[:stop]
    finite = np.isfinite(gamma)
    c = 1.0 - two_delta * rows.beta_up[:stop]
    reach0 = np.where(finite, two_delta * np.where(finite, gamma, 0.0), 0.0)
    dec = finite & (c < -PIVOT_EPS)
    inc = finite & ~dec
    if not dec.any():
        return [0] * (stop + 1), ([], [], [])
    cols_d = np.nonzero(dec.any(axis=0))[0]
    cols_e = np.nonzero(inc.any(axis=0))[0]
    # (I, D, E) crossing abscissae of every decreasing line with every nondecreasing one
    slope = c[:, None, cols_e] - c[:, cols_d, None]
    valid = dec[:, cols_d, None] & inc[:, None, cols_e]
    with np.errstate(invalid="ignore", divide="ignore"):
        cross = np.where(valid, (reach0[:, cols_d, None] - reach0[:, None, cols_e]) / np.where(valid, slope, 1.0),
                         -np.inf)
    p = np.full(c.shape, -np.inf)
    if cols_e.size:
        p[:, cols_d] = max_along(cross, axis=2)
    with np.errstate(divide="ignore"):
        ic = np.where(dec, -1.0 / np.where(dec, c, -1.0), 0.0)
    return flat_rows(dec, p, reach0, ic)


def _forward_pass(rows, delta, x_start, k_hi, u_first=None, previous=None, merge_from=None):
    """Greedy forward pass: the largest feasible u at every grid point that stays controllable,
    ``u_i = min(min_l(gamma_l - beta_l x_i), (K_{i+1} - x_i) / 2Δ_i)``. Returns (x (N+1,), u (N,)).

    With ``previous`` ((x, u) of an earlier solve) and ``merge_from`` (first grid point after
    which neither rows nor controllable sets changed), the pass stops as soon as it rejoins the
    earlier solution there and copies the rest."""
    n_int = delta.shape[0]
    two_delta = (2.0 * delta).tolist()
    x_max = np.minimum(k_hi[:-1], ENVELOPE_X_MAX)[:, None]
    finite = np.isfinite(rows.gamma)
    with np.errstate(invalid="ignore"):
        keep = envelope_mask(rows.gamma, rows.gamma - rows.beta_up * x_max, finite)
    offsets, (g_flat, b_flat) = flat_rows(keep, rows.gamma, rows.beta_up)
    k_hi = k_hi.tolist()
    x = [0.0] * (n_int + 1)
    u = [0.0] * n_int
    xi = x_start
    x[0] = xi
    prev_x = None if previous is None else previous[0].tolist()
    merge = n_int + 1 if previous is None else int(merge_from)
    for i in range(n_int):
        if i >= merge and xi == prev_x[i]:
            x[i:] = prev_x[i:]
            u[i:] = previous[1][i:].tolist()
            break
        td = two_delta[i]
        best = (k_hi[i + 1] - xi) / td
        for j in range(offsets[i], offsets[i + 1]):
            v = g_flat[j] - b_flat[j] * xi
            if v < best:
                best = v
        if i == 0 and u_first is not None:
            best = u_first
        u[i] = best
        xi = xi + td * best
        if xi < 0.0:
            xi = 0.0
        x[i + 1] = xi
    return np.array(x), np.array(u)


def _brake_pass(rows, delta, x_start):
    """Greedy braking pass: the most negative feasible u at every grid point,
    ``u_i = max_k(alpha_k - beta_k x_i)``, until the path speed reaches zero.

    Returns (x, u, last, stop_distance): the stop happens inside interval ``last - 1`` at
    ``stop_distance`` (rad of path) from its start, where ``x`` is 0; ``x``/``u`` are cut there."""
    n_int = delta.shape[0]
    two_delta = (2.0 * delta).tolist()
    mask = np.isfinite(rows.alpha)
    mask[:, -1] = False  # the row x_{i+1} >= 0 is handled by cutting the last interval
    offsets, (a_flat, b_flat) = flat_rows(mask, rows.alpha, rows.beta_lo)
    x = [0.0] * (n_int + 1)
    u = [0.0] * n_int
    xi = x_start
    x[0] = xi
    for i in range(n_int):
        td = two_delta[i]
        best = -np.inf
        for j in range(offsets[i], offsets[i + 1]):
            v = a_flat[j] - b_flat[j] * xi
            if v > best:
                best = v
        x_next = xi + td * best
        if x_next <= STOP_SPEED_EPS * x_start:
            u[i] = best
            x[i + 1] = 0.0
            distance = xi / (-2.0 * best) if best < 0.0 else 0.5 * td
            return np.array(x[:i + 2]), np.array(u[:i + 1]), i + 1, min(distance, 0.5 * td)
        u[i] = best
        xi = x_next
        x[i + 1] = xi
    return np.array(x), np.array(u), n_int, float(delta[-1])


def _tighten(solve_once, scale, n_intervals, changed_upto=None):
    """Solve → verify → tighten rounds shared by :func:`solve_fastest` and :func:`solve_brake`.

    ``solve_once(scale, changed_upto)`` solves on the rows of the current tightening scales (the
    intervals from ``changed_upto`` on are unchanged since the previous round; None in the first)
    and returns ``(grid, x, u, ratio)``, ``ratio`` ((I, 2)) the worst limit ratio inside each solved
    interval and its tightening target.
    ``changed_upto`` (one past the last interval whose scale changed since ``solve_once``'s previous call,
    None for a first call) lets the first round reuse that call's work.
    Intervals whose ratio exceeds ``1 + VERIFY_RTOL`` get their limits scaled down by
    ``ratio ** TIGHTEN_EXPONENT`` (or further, to where the collocation rows of the exceeded limit
    bind, see :func:`~industrial_motion.timing.grid.interval_ratio`) and the problem is solved again, at most ``MAX_TIGHTEN_ROUNDS`` times.

    Returns
    -------
    GridSolution
    Raises
    ------
    TimingError
        The limits are still exceeded beyond ``LIMIT_CHECK_RTOL`` after the last round.
    """
    streak = np.zeros(n_intervals)  # consecutive rounds each interval has been exceeded
    for rounds in range(1, MAX_TIGHTEN_ROUNDS + 1):
        sol_grid, x, u, ratio = solve_once(scale, changed_upto)
        worst = ratio[:, 0].max(initial=0.0)
        if worst <= 1.0 + VERIFY_RTOL or rounds == MAX_TIGHTEN_ROUNDS:
            break
        over = np.zeros(n_intervals)
        over[:ratio.shape[0]] = ratio[:, 0]
        target = np.ones(n_intervals)
        target[:ratio.shape[0]] = ratio[:, 1]
        bad = over > 1.0 + VERIFY_RTOL
        streak = np.where(bad, streak + 1.0, 0.0)
        # a limit that peaks between the collocation points is brought down to where they bind; an
        # interval exceeded again is pinned by its neighbours' speeds: tighten harder, and them too
        factor = np.ones(n_intervals)
        factor[bad] = np.maximum(np.minimum(over[bad] ** (-TIGHTEN_EXPONENT * 2.0 ** (streak[bad] - 1.0)),
                                            target[bad] / scale[bad]), TIGHTEN_FLOOR) * (1.0 - TIGHTEN_MARGIN)
        again = np.nonzero(streak > 1.0)[0]
        for side in (again - 1, again + 1):
            ok = (side >= 0) & (side < n_intervals)
            np.minimum.at(factor, side[ok], factor[again[ok]])
        bad = factor < 1.0
        scale[bad] *= factor[bad]
        changed_upto = int(np.nonzero(bad)[0].max()) + 1
    stuck = stranded_interval(x)
    if stuck is not None:
        raise TimingError(f"the motion comes to rest at both ends of grid interval {stuck} (s = {sol_grid[stuck]:.6g} "
                          "rad): the grid strands it")
    if worst > 1.0 + LIMIT_CHECK_RTOL:
        raise TimingError(f"limits still exceeded by a relative {worst - 1.0:.3g} (tolerance {LIMIT_CHECK_RTOL:g}) "
                          f"inside the grid after {rounds} tightening rounds")
    return GridSolution(sol_grid, x, u, times_from(sol_grid, x), rounds, scale[:sol_grid.shape[0] - 1].copy())


class _FastestRound:
    """One round of :func:`solve_fastest`: backward pass (controllable sets), greedy forward pass,
    verification of the intervals that changed since the previous round (warm start)."""

    def __init__(self, path, constraints, grid, x_start, x_end, u_first):
        self.path, self.constraints, self.grid = path, constraints, grid
        self.x_start, self.x_end, self.u_first = x_start, x_end, u_first
        self.delta = np.diff(grid)
        self.problem = IntervalProblem(path, constraints, grid)
        self.end_cap = point_speed_cap(path, constraints, grid[-1:])
        self.previous = None  # (k_hi, x, u, ratio) of the last round

    def __call__(self, scale, changed_upto):
        rows = self.problem.bounds(scale)
        delta, x_start, x_end, u_first = self.delta, self.x_start, self.x_end, self.u_first
        previous = self.previous
        if x_end > self.end_cap * (1.0 + SPEED_RTOL):
            raise UnreachableSpeed(f"end speed: path speed {np.sqrt(x_end):.6g} rad/s exceeds the largest "
                                   f"feasible {np.sqrt(self.end_cap):.6g} rad/s at the end of the path")
        k_hi, k_lo = _backward_pass(rows, delta, x_end, self.end_cap,
                                    None if previous is None else previous[0], changed_upto)
        if x_start > k_hi[0] * (1.0 + SPEED_RTOL) + 1e-300:
            raise UnreachableSpeed(
                f"start speed: path speed {np.sqrt(x_start):.6g} rad/s exceeds the largest speed "
                f"{np.sqrt(max(k_hi[0], 0.0)):.6g} rad/s from which the path can still end at speed "
                f"{np.sqrt(x_end):.6g} rad/s within the limits")
        if x_start < k_lo[0] * (1.0 - SPEED_RTOL) or np.any(k_lo > k_hi * (1.0 + SPEED_RTOL) + 1e-12):
            raise UnreachableSpeed(
                f"end speed: path speed {np.sqrt(x_end):.6g} rad/s at the end cannot be reached from start "
                f"speed {np.sqrt(x_start):.6g} rad/s within the limits")
        x0 = min(x_start, k_hi[0])
        if u_first is not None:
            lo = np.max(rows.alpha[0] - rows.beta_lo[0] * x0)
            hi = min(np.min(rows.gamma[0] - rows.beta_up[0] * x0), (k_hi[1] - x0) / (2.0 * delta[0]))
            if not (lo - ACCELERATION_RTOL * abs(lo) <= u_first <= hi + ACCELERATION_RTOL * abs(hi)):
                raise UnreachableSpeed(f"start acceleration: path acceleration {u_first:.6g} rad/s² is outside "
                                       f"the feasible range [{lo:.6g}, {hi:.6g}] rad/s² at the start")
        x, u = _forward_pass(rows, delta, x0, k_hi, u_first,
                             None if previous is None else previous[1:3], changed_upto)
        # x_N = x_{N-1} + 2Δu rounds to within a few ulps of x_{N-1} of the end speed (for x_end = 0,
        # a residual ṡ ~ 1e-9 rad/s would remain)
        if abs(x[-1] - x_end) <= END_SPEED_SNAP_RTOL * max(x_end, x[-2]):
            x[-1] = x_end
        if previous is not None:
            # re-verify only the intervals whose (x_i, x_{i+1}, u_i) changed
            px, pu = previous[1], previous[2]
            moved = np.nonzero((x[:-1] != px[:-1]) | (x[1:] != px[1:]) | (u != pu))[0]
            ratio = previous[3].copy()
            if moved.size:
                ratio[moved] = interval_ratio(self.path, self.constraints, self.grid, x, u, moved)
        else:
            ratio = interval_ratio(self.path, self.constraints, self.grid, x, u)
        self.previous = (k_hi, x, u, ratio)
        return self.grid, x, u, ratio


def solve_fastest(path, constraints, grid, x_start=0.0, x_end=0.0, u_first=None, scale=None):
    """Time-optimal timing on ``grid`` between two path speeds.

    Parameters
    ----------
    path : GeometricPath
    constraints : sequence of PathConstraint
    grid : (N + 1,) array, rad, strictly increasing, within [0, path.length]
    x_start, x_end : float, rad²/s² — squared path speed at the first / last grid point
    u_first : float, rad/s², optional — imposed path acceleration on the first interval
    scale : (N,) array, optional — initial tightening factors (default 1)

    Returns
    -------
    GridSolution

    Raises
    ------
    UnreachableSpeed
        ``x_start`` / ``x_end`` beyond what the limits allow (on the grid and on
        ``GRID_REFINEMENTS`` successive halvings of it, which are tried when a solve fails).
    """
    n = grid.shape[0] - 1
    scale = np.ones(n) if scale is None else np.array(scale, dtype=float)
    for refinement in range(GRID_REFINEMENTS + 1):
        try:
            return _tighten(_FastestRound(path, constraints, grid, x_start, x_end, u_first), scale.copy(),
                            grid.shape[0] - 1)
        except TimingError as exc:
            # a discretisation that strands the motion (rest at both ends of an interval) or whose
            # tightening does not converge is not a property of the path: solve on a finer grid
            if refinement == GRID_REFINEMENTS:
                raise exc
        grid = np.sort(np.concatenate([grid, 0.5 * (grid[:-1] + grid[1:])]))
        scale = np.repeat(scale, 2)


class FastestTiming:
    """:func:`solve_fastest` from rest to rest, solved again and again on one path and grid as the
    tightening scales of some intervals fall (the rounds of the jerk-limited timing): each solve reuses the
    previous one's interval rows, controllable sets after the last changed interval, forward pass where it
    rejoins, and verification of the intervals whose ``(x, u)`` did not change.

    Parameters
    ----------
    path, constraints, grid : as :func:`solve_fastest`
    """

    def __init__(self, path, constraints, grid):
        self.path, self.constraints, self.grid = path, constraints, grid
        self._round = _FastestRound(path, constraints, grid, 0.0, 0.0, None)
        self._scale = None  # scales of the round's last solve

    def solve(self, scale=None):
        """GridSolution for tightening scales ``scale`` ((N,) on :attr:`grid`, default 1). Where a solve
        does not converge, :func:`solve_fastest` solves on a refinement of the grid, and :attr:`grid`
        becomes that refinement (the next ``scale`` is on it: the solution's scales times factors)."""
        n = self.grid.shape[0] - 1
        scale = np.ones(n) if scale is None else np.array(scale, dtype=float)
        changed_upto = None
        if self._scale is not None:
            changed = np.nonzero(scale != self._scale)[0]
            changed_upto = int(changed[-1]) + 1 if changed.size else 0
        try:
            solution = _tighten(self._round, scale, n, changed_upto)
        except TimingError:
            solution = solve_fastest(self.path, self.constraints, self.grid, scale=scale)
            self.grid = solution.grid
            self._round = _FastestRound(self.path, self.constraints, self.grid, 0.0, 0.0, None)
            self._scale = None
            return solution
        self._scale = solution.scale
        return solution


def solve_brake(path, constraints, grid, x_start, scale=None):
    """Fastest stop on ``grid`` from squared path speed ``x_start`` (rad²/s²): greedy maximal braking.

    Parameters
    ----------
    path, constraints, grid : as :func:`solve_fastest`
    x_start : float, rad²/s²
    scale : (N,) array, optional — tightening factors; a stop reuses those of the motion it stops,
        on the same grid, so that greedy braking stays in its controllable sets

    Returns
    -------
    GridSolution
        Its grid ends at the stop point.

    Raises
    ------
    UnreachableSpeed
        ``x_start`` above the largest feasible speed at the first grid point.
    """
    delta = np.diff(grid)
    n = delta.shape[0]
    scale = np.ones(n) if scale is None else np.array(scale, dtype=float)
    problem = IntervalProblem(path, constraints, grid)

    def brake_once(scale, changed_upto):
        rows = problem.bounds(scale)
        cap0 = rows.x_cap[0]
        if x_start > cap0 * (1.0 + SPEED_RTOL) + 1e-300:
            raise UnreachableSpeed(f"path speed {np.sqrt(x_start):.6g} rad/s at s = {grid[0]:.6g} rad exceeds "
                                   f"the largest feasible {np.sqrt(cap0):.6g} rad/s")
        x, u, last, distance = _brake_pass(rows, delta, min(x_start, cap0))
        sol_grid = np.append(grid[:last], grid[last - 1] + distance)
        return sol_grid, x, u, interval_ratio(path, constraints, sol_grid, x, u)

    return _tighten(brake_once, scale, n)
