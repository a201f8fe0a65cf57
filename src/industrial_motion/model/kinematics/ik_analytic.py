"""Closed-form IK of ortho-parallel 6R arms with a spherical wrist (all 8 branches, batched).

The arm class is that of OPW (Brandstötter, Angerer, Hofbaur, "An analytical solution of the
inverse kinematics problem of industrial serial manipulators with an ortho-parallel basis and a
spherical wrist", 2014): joint 1's axis is perpendicular to joint 2's, joints 2 and 3 are
parallel, and the axes of joints 4, 5, 6 meet in the wrist centre W (4 ⟂ 5 ⟂ 6).  Instead of
typing OPW's seven lengths, every parameter is DERIVED from the model: the joint axes and
origins at q = 0 (product-of-exponentials form, :math:`T(q) = e^{\\hat\\xi_1 q_1} \\cdots
e^{\\hat\\xi_6 q_6} M`), in a canonical frame with z along axis 1 and y along axis 2.

Position (wrist centre :math:`W = p + R d`, d = tip -> W in the tip frame):

* q1 (shoulder): rotating W back by -q1 must bring its y coordinate to :math:`W_{0,y}` (rotations
  about axes parallel to y keep it):  :math:`W_y \\cos q_1 - W_x \\sin q_1 = W_{0,y}`, i.e.
  :math:`q_1 = \\varphi \\pm \\arccos(W_{0,y}/\\rho)`, :math:`\\rho = \\sqrt{W_x^2+W_y^2}`,
  :math:`\\varphi = \\mathrm{atan2}(-W_x, W_y)` (Paden-Kahan subproblem 3 form).
* q3 (elbow): in the xz plane, :math:`|p_{23} + R_y(\\theta_3) w_3|^2 = |v|^2` with
  :math:`p_{23}` axis 2 -> axis 3 and :math:`w_3` axis 3 -> W0:
  :math:`A_3\\cos\\theta_3 + B_3\\sin\\theta_3 = K_3`, :math:`\\theta_3 = \\psi_3 \\pm
  \\arccos(K_3/\\rho_3)`; :math:`q_3 = s_3 \\theta_3` with :math:`s_3 = u_3 \\cdot u_2 = \\pm 1`.
* q2: the planar rotation taking :math:`p_{23} + R_y(\\theta_3) w_3` onto v (subproblem 1).

Orientation: with :math:`u_6 = R(u_5, \\psi_5) u_4` and :math:`E = [u_4, u_5, u_4 \\times u_5]`,
:math:`E^T R_y(-(q_2+\\theta_3)) R_z(-q_1) R_t R_M^T R(u_5, \\psi_5) E = R_x(q_4) R_y(q_5+\\psi_5) R_x(q_6)`,
an X-Y-X Euler decomposition with two wrist branches.

Branch id = 4 * shoulder + 2 * elbow + wrist, each bit 1 for the "-" root.  Each branch is
repeated for every equivalent joint value q ± 2πk inside the limits (IRB 120 joint 6 spans
±400°: up to three), so the slot layout is fixed per model and batches stack.  At the wrist
singularity (q5 = -ψ5) only q4 + q6 is determined; q4 is set to the reference (seed) value.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from industrial_motion.errors import UnreachablePose
from industrial_motion.model.kinematics.fk import fk
from industrial_motion.model.kinematics.pose import check_pose, check_poses
from industrial_motion.model.kinematics.opw_geometry import STRUCTURE_TOLERANCE, derive_geometry
from industrial_motion.model.limits import LIMIT_TOLERANCE
from industrial_motion.model.kinematics.ik_scalar import (ACOS_SLACK, TURN_COUNT_EPS, TWO_PI, WRIST_SINGULAR_SIN,
                                                         ScalarOpwBranches)

@dataclass(frozen=True)
class IkSolutions:
    """Every IK solution of one pose.

    Attributes
    ----------
    q : (B, n) array, rad; NaN where the branch has no geometric solution.
    valid : (B,) bool, the branch exists and every joint is within its limits.
    branch : (B,) int, branch id 0..7 (4 * shoulder + 2 * elbow + wrist).
    """

    q: np.ndarray
    valid: np.ndarray
    branch: np.ndarray


def _plus_minus_cos_sin(c_base, s_base, c_delta, s_delta, shape):
    """cos and sin of base ± delta (last axis: "+", "-") by the addition theorems, arrays of ``shape``."""
    cc, ss, cs, sc = c_base * c_delta, s_base * s_delta, c_base * s_delta, s_base * c_delta
    c = np.empty(shape)
    s = np.empty(shape)
    c[..., 0], c[..., 1] = cc - ss, cc + ss
    s[..., 0], s[..., 1] = sc + cs, sc - cs
    return c, s


class AnalyticIk(ScalarOpwBranches):
    """All-branch closed-form IK for an OPW-class RobotModel (see module docstring).

    Raises
    ------
    NotOrthoParallel
        If the model is not ortho-parallel with a spherical wrist (:func:`derive_geometry`).
    """

    def __init__(self, model):
        geometry = derive_geometry(model)
        self.model = model
        self.geometry = geometry
        self._lower = np.asarray(model.lower, dtype=float)
        self._upper = np.asarray(model.upper, dtype=float)
        counts = [int(math.floor((hi - lo) / TWO_PI + TURN_COUNT_EPS)) + 1 for lo, hi in zip(self._lower, self._upper)]
        shifts = np.array(list(itertools.product(*[range(c) for c in counts])), dtype=float) * TWO_PI  # (S, n)
        self._shifts = shifts
        self.n_slots_per_branch = shifts.shape[0]
        self.branch = np.repeat(np.arange(8), self.n_slots_per_branch)
        self.branch.setflags(write=False)  # shared by every IkSolutions (and cached instances)
        self._single_joint_indices = tuple(j for j, c in enumerate(counts) if c == 1)
        # for each joint spanning more than 2π: (joint, (S,) shift of that joint in each slot)
        self._multi_slot_shifts = tuple((j, shifts[:, j].copy()) for j, c in enumerate(counts) if c > 1)
        self._canon_identity = bool(np.array_equal(geometry.base_M_canon[:3, :3], np.eye(3)))
        self._e_entries = [[float(geometry.wrist_basis[j, i]) for i in range(3)] for j in range(3)]
        self._c_psi3, self._s_psi3 = math.cos(geometry.psi3), math.sin(geometry.psi3)
        self._outer = math.hypot(*geometry.p23) + math.hypot(*geometry.w3)
        self._inner = abs(math.hypot(*geometry.p23) - math.hypot(*geometry.w3))
        self._e_identity = bool(np.array_equal(geometry.wrist_basis, np.eye(3)))
        self._float_geometry()

    @property
    def n_solutions(self) -> int:
        """B: number of solution slots (8 branches x equivalent-angle combinations)."""
        return self.branch.shape[0]

    # ------------------------------------------------------------------ batched core (numpy)

    def _branches(self, poses, ref):
        """Raw branch solutions (N, 8, 6) (NaN where none) and the reach distance (N,) m."""
        g = self.geometry
        n = poses.shape[0]
        r_c, w = self._canonical_target(poses)
        wx, wy, wz = w[:, 0], w[:, 1], w[:, 2]
        q1, c1, s1, bad1, rho = self._shoulder_roots(wx, wy, ref)
        vx = c1 * wx[:, None] + s1 * wy[:, None] - g.axis2_point[0]  # (N, 2)
        vz = (wz - g.axis2_point[1])[:, None]  # (N, 1)
        theta3, c3, s3, bad3, reach2 = self._elbow_roots(vx, vz)
        q2, c23, s23 = self._upper_arm_angle(vx, vz, c3, s3)
        (q4a, q5a, q6a), (q4b, q5b, q6b) = self._wrist_roots(r_c, c1, s1, c23, s23, ref)
        out = np.empty((n, 2, 2, 2, 6))
        out[..., 0] = q1[:, :, None, None]
        out[..., 1] = q2[..., None]
        out[..., 2] = (g.axis3_sign * theta3)[..., None]
        out[..., 0, 3], out[..., 1, 3] = q4a, q4b
        out[..., 0, 4], out[..., 1, 4] = q5a, q5b
        out[..., 0, 5], out[..., 1, 5] = q6a, q6b
        exists13 = ~bad1[:, None] & ~bad3  # (N, 2): this shoulder root has elbow roots
        out = out.reshape(n, 8, 6)
        if not exists13.all():
            out[~np.repeat(exists13, 4, axis=1)] = np.nan
        return out, self._reach_distance(reach2, exists13, bad1, rho)

    def _canonical_target(self, poses):
        """Canonical frame: :math:`r_c = R_{bc}^T R` (N, 3, 3), :math:`w = R_{bc}^T (p + R d - o_{bc})` (N, 3) m."""
        g = self.geometry
        rot_bc = g.base_M_canon[:3, :3]
        r_t = poses[:, :3, :3]
        w = poses[:, :3, 3] + r_t @ g.tip_to_wrist - g.base_M_canon[:3, 3]
        if self._canon_identity:
            return r_t, w
        return rot_bc.T @ r_t, w @ rot_bc

    def _shoulder_roots(self, wx, wy, ref):
        """The two shoulder roots :math:`q_1 = \\varphi \\pm \\arccos(W_{0,y}/\\rho)` (N, 2) rad.

        Returns q1 and its cos c1 / sin c1 (N, 2), bad1 (N,) (no root) and ρ (N,) m.  On axis 1
        (ρ ≈ 0) q1 is free: φ is taken from the reference ``ref[:, 0]``.
        """
        n = wx.shape[0]
        rho = np.hypot(wx, wy)
        c_lat = self.geometry.wrist_zero[1]
        degenerate = rho < STRUCTURE_TOLERANCE
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio1 = np.where(degenerate, 0.0, c_lat / rho)
        phi = np.arctan2(-wx, wy)
        with np.errstate(divide="ignore", invalid="ignore"):
            c_phi, s_phi = wy / rho, -wx / rho
        if degenerate.any():
            phi = np.where(degenerate, ref[:, 0] - 0.5 * np.pi, phi)
            c_phi, s_phi = np.where(degenerate, np.cos(phi), c_phi), np.where(degenerate, np.sin(phi), s_phi)
        bad1 = np.abs(ratio1) > 1.0 + ACOS_SLACK
        cd1 = np.clip(ratio1, -1.0, 1.0)
        delta1 = np.arccos(cd1)
        sd1 = np.sqrt((1.0 - cd1) * (1.0 + cd1))  # sin(delta1), consistent with arccos
        q1 = np.empty((n, 2))
        q1[:, 0], q1[:, 1] = phi + delta1, phi - delta1
        c1, s1 = _plus_minus_cos_sin(c_phi, s_phi, cd1, sd1, (n, 2))
        return q1, c1, s1, bad1, rho

    def _elbow_roots(self, vx, vz):
        """The two elbow roots :math:`\\theta_3 = \\psi_3 \\pm \\arccos(K_3/\\rho_3)` per shoulder root.

        vx (N, 2), vz (N, 1): wrist centre relative to axis 2 in the arm plane, m.  Returns θ3, its
        cos c3 / sin s3 (N, 2, 2), bad3 (N, 2) (no root) and the squared reach |v|² (N, 2) m².
        """
        g = self.geometry
        reach2 = vx * vx + vz * vz
        ratio3 = (0.5 * reach2 - g.k3_offset) / g.rho3
        bad3 = np.abs(ratio3) > 1.0 + ACOS_SLACK
        cd3 = np.clip(ratio3, -1.0, 1.0)
        delta3 = np.arccos(cd3)
        sd3 = np.sqrt((1.0 - cd3) * (1.0 + cd3))
        theta3 = np.empty(vx.shape + (2,))
        theta3[:, :, 0], theta3[:, :, 1] = g.psi3 + delta3, g.psi3 - delta3
        c3, s3 = _plus_minus_cos_sin(self._c_psi3, self._s_psi3, cd3, sd3, vx.shape + (2,))
        return theta3, c3, s3, bad3, reach2

    def _upper_arm_angle(self, vx, vz, c3, s3):
        """q2 (N, 2, 2) rad taking :math:`p_{23} + R_y(\\theta_3) w_3` onto v, cos and sin of q2 + θ3.

        With the wrist centre on axis 2 q2 is arbitrary: 0 is taken."""
        g = self.geometry
        ax = g.p23[0] + c3 * g.w3[0] + s3 * g.w3[1]
        az = g.p23[1] - s3 * g.w3[0] + c3 * g.w3[1]
        vxe, vze = vx[:, :, None], vz[:, :, None]
        y_q2 = az * vxe - ax * vze
        x_q2 = ax * vxe + az * vze
        q2 = np.arctan2(y_q2, x_q2)  # (N, 2, 2)
        r_q2 = np.hypot(x_q2, y_q2)
        with np.errstate(divide="ignore", invalid="ignore"):
            c2, s2 = x_q2 / r_q2, y_q2 / r_q2
        if not (r_q2 > 0).all():
            zero = ~(r_q2 > 0)
            q2, c2, s2 = np.where(zero, 0.0, q2), np.where(zero, 1.0, c2), np.where(zero, 0.0, s2)
        return q2, c2 * c3 - s2 * s3, s2 * c3 + c2 * s3

    def _wrist_roots(self, r_c, c1, s1, c23, s23, ref):
        """The two wrist roots ((q4, q5, q6) "+", (q4, q5, q6) "-"), each (N, 2, 2) rad.

        X-Y-X decomposition :math:`M_x = E^T R_y(-(q_2+\\theta_3)) R_z(-q_1) r_c K = R_x(q_4)
        R_y(q_5 + \\psi_5) R_x(q_6)`.  At the wrist singularity (|sin β| < WRIST_SINGULAR_SIN) only
        q4 ± q6 is determined: q4 is the reference ``ref[:, 3]`` and both roots coincide.
        """
        g = self.geometry
        h = r_c @ g.orientation_const  # (N, 3, 3)
        cq, sq = c1[:, :, None], s1[:, :, None]
        z0 = cq * h[:, None, 0, :] + sq * h[:, None, 1, :]  # (N, 2, 3)  row 0 of Rz(-q1) h
        z1 = cq * h[:, None, 1, :] - sq * h[:, None, 0, :]  # row 1
        z2 = h[:, None, 2, :]  # row 2, (N, 1, 3)
        cp, sp = c23[..., None], s23[..., None]  # (N, 2, 2, 1)
        rows = (cp * z0[:, :, None, :] - sp * z2[:, :, None, :],  # Ry(-a) = [[c,0,-s],[0,1,0],[s,0,c]]
                np.broadcast_to(z1[:, :, None, :], cp.shape[:-1] + (3,)),
                sp * z0[:, :, None, :] + cp * z2[:, :, None, :])
        m00, m01, m02 = self._mx(rows, 0, 0), self._mx(rows, 0, 1), self._mx(rows, 0, 2)
        m10, m20 = self._mx(rows, 1, 0), self._mx(rows, 2, 0)
        m11, m12, m21, m22 = self._mx(rows, 1, 1), self._mx(rows, 1, 2), self._mx(rows, 2, 1), self._mx(rows, 2, 2)
        sb = np.sqrt(m01 * m01 + m02 * m02)
        beta = np.arctan2(sb, m00)
        q4a = np.arctan2(m10, -m20)
        r4 = np.hypot(m10, m20)
        singular = sb < WRIST_SINGULAR_SIN
        with np.errstate(divide="ignore", invalid="ignore"):
            c4, s4 = -m20 / r4, m10 / r4
        q5a, q5b = beta - g.psi5, -beta - g.psi5
        if singular.any():
            ref4 = np.broadcast_to(ref[:, 3][:, None, None], q4a.shape)
            q4a = np.where(singular, ref4, q4a)
            c4, s4 = np.where(singular, np.cos(ref4), c4), np.where(singular, np.sin(ref4), s4)
        # q6 from row 1 of Rx(-q4) Mx = Ry(beta) Rx(q6) = [0, cos q6, -sin q6]: consistent with the
        # computed q4 even when sin(beta) is tiny and q4 itself is ill-conditioned
        q6a = np.arctan2(-(c4 * m12 + s4 * m22), c4 * m11 + s4 * m21)
        q4b, q6b = q4a + np.pi, q6a + np.pi
        if singular.any():
            q4b = np.where(singular, q4a, q4b)
            q6b = np.where(singular, q6a, q6b)
            q5b = np.where(singular, q5a, q5b)
        return (q4a, q5a, q6a), (q4b, q5b, q6b)

    def _reach_distance(self, reach2, exists13, bad1, rho):
        """Distance (N,) m of the wrist centre from its reachable set, 0 where some branch exists."""
        reach = np.sqrt(reach2)
        dist3 = np.where(reach > self._outer, reach - self._outer, self._inner - reach).min(axis=1)
        none = ~exists13.any(axis=1)
        return np.where(none, np.where(bad1, abs(self.geometry.wrist_zero[1]) - rho, dist3), 0.0)

    def _mx(self, rows, i, k):
        """Entry (i, k) of E^T rows, skipping the zero entries of E (E is often a signed permutation)."""
        total = None
        for j in range(3):
            e = self._e_entries[j][i]
            if e == 0.0:
                continue
            term = rows[j][..., k] if e == 1.0 else e * rows[j][..., k]
            total = term if total is None else total + term
        return total

    def _expand(self, raw):
        """Raw (N, 8, 6) -> every 2π-equivalent slot (N, B, 6) and validity (N, B).

        Validity is decided on the (N, 8, 6) base values (the smallest equivalent >= lower) and the
        per-slot shifts of the joints whose range exceeds 2π, so only the output itself is (N, B, 6).
        Limits are inclusive with LIMIT_TOLERANCE: values within it beyond a limit are set onto it.
        """
        lo, hi = self._lower, self._upper
        n = raw.shape[0]
        floor_value = lo - LIMIT_TOLERANCE
        base = raw - floor_value
        base -= TWO_PI * np.floor(base * (1.0 / TWO_PI))  # in [0, 2π) (np.mod is several times slower)
        base += floor_value  # in [lo - tol, lo - tol + 2π); NaN stays NaN
        np.maximum(base, lo, out=base)  # onto the lower limit from within the tolerance (NaN stays NaN)
        head = hi - base
        ok = None
        for j in self._single_joint_indices:  # explicit AND: np.all over a length-6 axis is slow
            ok_j = head[..., j] >= -LIMIT_TOLERANCE  # NaN compares False
            if (ok_j & (head[..., j] < 0)).any():
                base[..., j] = np.where(ok_j & (head[..., j] < 0), hi[j], base[..., j])
            ok = ok_j if ok is None else ok & ok_j
        if ok is None:
            ok = ~np.isnan(base[..., 0])
        valid = np.broadcast_to(ok[:, :, None], (n, 8, self.n_slots_per_branch))
        for j, shift in self._multi_slot_shifts:
            valid = valid & (shift <= head[..., j, None] + LIMIT_TOLERANCE)
        q = (base[:, :, None, :] + self._shifts).reshape(n, self.n_solutions, 6)
        for j, _ in self._multi_slot_shifts:
            qj = q[..., j]
            near = (qj > hi[j]) & (qj <= hi[j] + LIMIT_TOLERANCE)
            if near.any():
                q[..., j] = np.where(near, hi[j], qj)
        return q, valid.reshape(n, self.n_solutions)

    def solve_batch(self, poses, reference=None):
        """All solutions of N poses.

        Parameters
        ----------
        poses : (N, 4, 4) array, base_M_tip (m).
        reference : (N, 6) array or None, rad; joint values used where the solution is not
            unique (wrist singularity: q4; shoulder singularity: q1). Default zeros.

        Returns
        -------
        q : (N, B, 6) array, rad (NaN where a branch has no geometric solution).
        valid : (N, B) bool.
        """
        poses = check_poses(poses)
        ref = np.zeros((poses.shape[0], 6)) if reference is None else np.asarray(reference, dtype=float)
        raw, _ = self._branches(poses, ref)
        return self._expand(raw)

    def solve(self, base_M_tip, reference=None) -> IkSolutions:
        """All solutions (IkSolutions) of one pose; see :meth:`solve_batch`."""
        pose = check_pose(base_M_tip, "base_M_tip")
        if reference is None:
            q, valid = self._solve_scalar(pose, 0.0, 0.0)
        else:
            ref = self.model.check_configuration(reference, "reference")
            q, valid = self._solve_scalar(pose, float(ref[0]), float(ref[3]))
        return IkSolutions(q, valid, self.branch)

    def nearest(self, base_M_tip, seed) -> np.ndarray:
        """The valid solution (6,) closest to ``seed`` (Euclidean in joint space, rad).

        Raises
        ------
        UnreachablePose
            No branch is valid; ``distance`` (m) is the wrist centre's distance from its
            reachable set when the position is out of reach, else 0 (joint limits).
        """
        seed = self.model.check_configuration(seed, "seed")
        pose = check_pose(base_M_tip, "base_M_tip")
        best = self._nearest_scalar(pose, seed.tolist())
        if best is None:
            q, _ = self._solve_scalar(pose, float(seed[0]), float(seed[3]))
            raise self._unreachable(pose, seed, q)
        return np.array(best)

    def nearest_batch(self, poses, seeds):
        """Nearest valid solutions (N, 6) and a found flag (N,) for N poses and seeds (N, 6)."""
        seeds = np.asarray(seeds, dtype=float)
        q, valid = self.solve_batch(poses, seeds)
        d = np.where(valid, np.sum((q - seeds[:, None, :]) ** 2, axis=2), np.inf)
        k = np.argmin(d, axis=1)
        found = valid[np.arange(len(k)), k]
        return q[np.arange(len(k)), k], found

    def _unreachable(self, pose, seed, q):
        _, distance = self._branches(pose[None], seed[None])
        dist = float(distance[0])
        if dist > 0:
            err = UnreachablePose(
                f"pose out of reach: wrist centre is {dist:.6g} m outside its reachable set (joint limits ignored)"
            )
        elif np.isnan(q).all():
            err = UnreachablePose("pose out of reach")
        else:
            err = UnreachablePose(
                f"pose reachable only outside the joint limits: none of the 8 branches (and their ±2π "
                f"equivalents) lies within {np.round(self._lower, 4).tolist()} .. {np.round(self._upper, 4).tolist()} rad"
            )
        err.distance = dist
        return err

    def branch_of(self, q) -> int:
        """Branch id (0..7) of a configuration q (6,) rad, consistent with :meth:`solve`."""
        q = self.model.check_configuration(q)
        g = self.geometry
        pose = fk(self.model, q)
        rot_bc = g.base_M_canon[:3, :3]
        w = rot_bc.T @ (pose[:3, 3] + pose[:3, :3] @ g.tip_to_wrist - g.base_M_canon[:3, 3])
        phi = math.atan2(-w[0], w[1])
        shoulder = 1 if math.sin(q[0] - phi) < 0 else 0
        elbow = 1 if math.sin(g.axis3_sign * q[2] - g.psi3) < 0 else 0
        wrist = 1 if math.sin(q[4] + g.psi5) < 0 else 0
        return 4 * shoulder + 2 * elbow + wrist
