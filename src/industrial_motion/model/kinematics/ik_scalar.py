"""Single-pose path of the closed-form OPW IK (:mod:`.ik_analytic`): the same roots in Python floats.

For one pose, numpy's per-call overhead dominates the batched solution; these methods compute the
same branches (shoulder q1, elbow q3 and q2, wrist q4-q6, see :mod:`.ik_analytic`'s docstring for the
equations) with ``math`` on floats, bit-identical to the batched path. :class:`ScalarOpwBranches` is a
base of :class:`~.ik_analytic.AnalyticIk`, which owns the geometry these methods read.
"""
import math
from math import atan2, cos, hypot, pi, sin

import numpy as np

from industrial_motion.model.kinematics.opw_geometry import STRUCTURE_TOLERANCE
from industrial_motion.model.limits import LIMIT_TOLERANCE

#: |sin β| of the wrist below which the X-Y-X decomposition is treated as singular.
WRIST_SINGULAR_SIN = 1e-12
#: Relative slack on the arccos arguments (|x| ≤ 1 + slack is clipped to ±1, beyond it unreachable).
ACOS_SLACK = 1e-10
TWO_PI = 2.0 * math.pi
#: Guard against floating-point drift when counting the 2π turns that fit in a joint range (in turns).
TURN_COUNT_EPS = 1e-9


class ScalarOpwBranches:
    """The single-pose (float) methods of :class:`~.ik_analytic.AnalyticIk` (it calls
    ``_float_geometry`` once its geometry is derived)."""


    def _float_geometry(self):
        g = self.geometry
        self._f_rbc = g.base_M_canon[:3, :3].T.tolist()
        self._f_obc = g.base_M_canon[:3, 3].tolist()
        self._f_d = g.tip_to_wrist.tolist()
        self._f_k = g.orientation_const.tolist()
        self._f_lower = self._lower.tolist()
        self._f_upper = self._upper.tolist()
        self._f_multi = [hi - lo >= TWO_PI for lo, hi in zip(self._f_lower, self._f_upper)]
        self._f_shifts = [tuple(row) for row in self._shifts.tolist()]
        self._f_consts = (
            float(g.wrist_zero[1]), float(g.axis2_point[0]), float(g.axis2_point[1]),
            float(g.p23[0]), float(g.p23[1]), float(g.w3[0]), float(g.w3[1]),
            float(g.axis3_sign), float(g.psi3), float(g.psi5), float(g.k3_offset), float(g.rho3),
        )
        self._f_psi5 = float(g.psi5)

    def _solve_scalar(self, pose, ref1, ref4):
        """Same result as ``_expand(_branches(...))`` for one pose: (B, 6) q and (B,) valid, in floats."""
        raw = self._branches_scalar(pose, ref1, ref4)
        lower, upper = self._f_lower, self._f_upper
        limits = tuple(zip(lower, upper))
        fmod = math.fmod
        single, multi = self._single_joint_indices, tuple(j for j, _ in self._multi_slot_shifts)
        rows = []
        valid = []
        nan_rows = [[math.nan] * 6] * self.n_slots_per_branch
        for sol in raw:
            if sol[0] != sol[0]:
                rows.extend(nan_rows)
                valid.extend([False] * self.n_slots_per_branch)
                continue
            base = []
            for (lo, _), v in zip(limits, sol):
                floor_value = lo - LIMIT_TOLERANCE
                b = floor_value + fmod(v - floor_value, TWO_PI)
                b = b + TWO_PI if b < floor_value else b
                base.append(b if b >= lo else lo)
            base_ok = True
            for j in single:
                if base[j] > upper[j]:
                    if base[j] > upper[j] + LIMIT_TOLERANCE:
                        base_ok = False
                    else:
                        base[j] = upper[j]
            for shift in self._f_shifts:
                row = base.copy()
                ok = base_ok
                for j in multi:
                    v = row[j] + shift[j]
                    if v > upper[j]:
                        if v > upper[j] + LIMIT_TOLERANCE:
                            ok = False
                        else:
                            v = upper[j]
                    row[j] = v
                rows.append(row)
                valid.append(ok)
        return np.array(rows), np.array(valid)

    def _nearest_scalar(self, pose, seed):
        """Nearest valid solution to seed (list of 6 floats) or None.

        The squared joint distance is a sum over joints, so each joint independently takes the
        2π-equivalent within its limits that is closest to the seed.
        """
        raw = self._branches_scalar(pose, seed[0], seed[3])
        best, best_d = None, math.inf
        fmod, floor = math.fmod, math.floor
        joints = tuple(zip(self._f_lower, self._f_upper, self._f_multi, seed))
        for sol in raw:
            if sol[0] != sol[0]:  # NaN: branch does not exist
                continue
            total = 0.0
            chosen = []
            for (lo, hi, multi, sj), v in zip(joints, sol):
                if not (lo <= v <= hi) or multi:
                    floor_value = lo - LIMIT_TOLERANCE
                    v = floor_value + fmod(v - floor_value, TWO_PI)
                    if v < floor_value:
                        v += TWO_PI
                    if v < lo:
                        v = lo
                    if v > hi:
                        if v > hi + LIMIT_TOLERANCE:
                            break
                        v = hi
                    elif multi:
                        # candidates v + 2πk <= hi; take the one nearest to the seed
                        k = floor((sj - v) / TWO_PI + 0.5)
                        if k > 0:
                            kmax = floor((hi + LIMIT_TOLERANCE - v) / TWO_PI)
                            v = min(v + (k if k < kmax else kmax) * TWO_PI, hi)
                dv = v - sj
                total += dv * dv
                if total >= best_d:
                    break
                chosen.append(v)
            else:
                best, best_d = chosen, total
        return best

    def _branches_scalar(self, pose, ref1, ref4):
        """Raw branch solutions, list of 8 lists of 6 floats (NaN where none): :meth:`_branches` in floats.

        Branch id 4 * shoulder + 2 * elbow + wrist (module docstring): the shoulder roots, per
        shoulder root the elbow roots and q2, per elbow root the two wrist roots.
        """
        w, h = self._canonical_target_scalar(pose)
        out = [[math.nan] * 6] * 8
        shoulder = self._shoulder_roots_scalar(w[0], w[1], ref1)
        if shoulder is not None:
            self._arm_branches_scalar(out, 0, shoulder[0], w, h, ref4)
            self._arm_branches_scalar(out, 4, shoulder[1], w, h, ref4)
        return out

    def _shoulder_roots_scalar(self, wx, wy, ref1):
        """The two shoulder roots :math:`q_1 = \\varphi \\pm \\arccos(W_{0,y}/\\rho)` rad (module
        docstring, Paden-Kahan subproblem 3 form), or None when no q1 brings the wrist centre to
        :math:`W_{0,y}`. On axis 1 (ρ ≈ 0) q1 is free: φ is taken from the reference ``ref1``.
        :meth:`_shoulder_roots` in floats."""
        c_lat = self._f_consts[0]
        rho = hypot(wx, wy)
        if rho < STRUCTURE_TOLERANCE:
            phi, ratio1 = ref1 - 0.5 * math.pi, 0.0
        else:
            phi, ratio1 = atan2(-wx, wy), c_lat / rho
        if abs(ratio1) > 1.0 + ACOS_SLACK:
            return None
        delta1 = math.acos(-1.0 if ratio1 < -1.0 else (1.0 if ratio1 > 1.0 else ratio1))
        return phi + delta1, phi - delta1

    def _arm_branches_scalar(self, out, b1, q1, w, h, ref4):
        """Fill ``out[b1:b1 + 4]`` for the shoulder root q1: the elbow roots :math:`\\theta_3 = \\psi_3
        \\pm \\arccos(K_3/\\rho_3)`, q2 taking :math:`p_{23} + R_y(\\theta_3) w_3` onto v (subproblem 1),
        and both wrist roots of each; left NaN when the wrist centre is out of the elbow's reach.
        :meth:`_elbow_roots` and :meth:`_upper_arm_angle` in floats."""
        (_, a2x, a2z, p23x, p23z, w3x, w3z, s3sign, psi3, _, k3_offset, rho3) = self._f_consts
        wx, wy, wz = w
        h0, h1, h2 = h
        c1, s1 = cos(q1), sin(q1)
        vx = c1 * wx + s1 * wy - a2x
        vz = wz - a2z
        ratio3 = (0.5 * (vx * vx + vz * vz) - k3_offset) / rho3
        if abs(ratio3) > 1.0 + ACOS_SLACK:
            return
        delta3 = math.acos(-1.0 if ratio3 < -1.0 else (1.0 if ratio3 > 1.0 else ratio3))
        z = ((c1 * h0[0] + s1 * h1[0], c1 * h0[1] + s1 * h1[1], c1 * h0[2] + s1 * h1[2]),  # Rz(-q1) h
             (c1 * h1[0] - s1 * h0[0], c1 * h1[1] - s1 * h0[1], c1 * h1[2] - s1 * h0[2]),
             h2)
        for b, th3 in ((b1, psi3 + delta3), (b1 + 2, psi3 - delta3)):
            c3, s3 = cos(th3), sin(th3)
            ax = p23x + c3 * w3x + s3 * w3z
            az = p23z - s3 * w3x + c3 * w3z
            q2 = atan2(az * vx - ax * vz, ax * vx + az * vz)
            q3 = s3sign * th3
            q4a, q5a, q6a, q4b, q5b, q6b = self._wrist_roots_scalar(z, q2 + th3, ref4)
            out[b] = [q1, q2, q3, q4a, q5a, q6a]
            out[b + 1] = [q1, q2, q3, q4b, q5b, q6b]

    def _wrist_roots_scalar(self, z, ph, ref4):
        """The two wrist roots (q4, q5, q6 "+", then q4, q5, q6 "-") rad of :math:`z = R_z(-q_1) h`
        (rows) and ph = q2 + θ3: X-Y-X decomposition :math:`E^T R_y(-ph) z = R_x(q_4) R_y(q_5 + \\psi_5)
        R_x(q_6)`. At the wrist singularity (|sin β| < WRIST_SINGULAR_SIN) q4 is the reference
        ``ref4`` and both roots coincide. :meth:`_wrist_roots` in floats."""
        (z00, z01, z02), (z10, z11, z12), (z20, z21, z22) = z
        cp, sp = cos(ph), sin(ph)
        rows = (
            (cp * z00 - sp * z20, cp * z01 - sp * z21, cp * z02 - sp * z22),
            (z10, z11, z12),
            (sp * z00 + cp * z20, sp * z01 + cp * z21, sp * z02 + cp * z22),
        )
        if self._e_identity:
            m = rows
        else:
            e = self._e_entries
            m = [[e[0][i] * rows[0][k] + e[1][i] * rows[1][k] + e[2][i] * rows[2][k] for k in range(3)] for i in range(3)]
        m0, m1, m2 = m
        sb = hypot(m0[1], m0[2])
        beta = atan2(sb, m0[0])
        if sb < WRIST_SINGULAR_SIN:
            q4a = ref4
            c4, s4 = cos(ref4), sin(ref4)
        else:
            q4a = atan2(m1[0], -m2[0])
            r4 = hypot(m1[0], m2[0])
            c4, s4 = -m2[0] / r4, m1[0] / r4
        q6a = atan2(-(c4 * m1[2] + s4 * m2[2]), c4 * m1[1] + s4 * m2[1])
        q5a = beta - self._f_psi5
        if sb < WRIST_SINGULAR_SIN:
            return q4a, q5a, q6a, q4a, q5a, q6a
        return q4a, q5a, q6a, q4a + pi, -beta - self._f_psi5, q6a + pi

    def _canonical_target_scalar(self, pose):
        """Wrist centre (wx, wy, wz) m and rows of :math:`h = R_{bc}^T R K`: :meth:`_canonical_target` in floats."""
        t = pose.tolist()
        r = self._f_rbc  # rot_bc^T, rows
        d0, d1, d2 = self._f_d
        ob = self._f_obc
        t0, t1, t2 = t[0], t[1], t[2]
        px = t0[3] + t0[0] * d0 + t0[1] * d1 + t0[2] * d2 - ob[0]
        py = t1[3] + t1[0] * d0 + t1[1] * d1 + t1[2] * d2 - ob[1]
        pz = t2[3] + t2[0] * d0 + t2[1] * d1 + t2[2] * d2 - ob[2]
        wx = r[0][0] * px + r[0][1] * py + r[0][2] * pz
        wy = r[1][0] * px + r[1][1] * py + r[1][2] * pz
        wz = r[2][0] * px + r[2][1] * py + r[2][2] * pz
        (k00, k01, k02), (k10, k11, k12), (k20, k21, k22) = self._f_k
        if self._canon_identity:
            rc = (t0, t1, t2)
        else:
            rc = [[r[i][0] * t0[k] + r[i][1] * t1[k] + r[i][2] * t2[k] for k in range(3)] for i in range(3)]
        h = [
            (a * k00 + b * k10 + c * k20, a * k01 + b * k11 + c * k21, a * k02 + b * k12 + c * k22)
            for a, b, c in ((row[0], row[1], row[2]) for row in rc)
        ]
        return (wx, wy, wz), h
