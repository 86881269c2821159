"""The closed form of the planar hand: palm poses, joint vectors and margins of a branch, batched.

For a fixed abduction ``a`` finger i moves on a line of the palm frame (base ``b_i``, direction
``d_i``, normal ``m_i``). A palm pose ``(theta, t)`` puts contact ``p_i`` on line i when
``(R(theta) m_i) . (p_i - t) = m_i . b_i``. With three fingers the three equations in ``t`` are
consistent only when a 3x3 determinant vanishes; since rotations keep cross products, it is
``A(a) cos(theta) + B(a) sin(theta) + C(a)``: zero, one (tangent) or two palm angles. ``t``
then solves the two best-conditioned equations (the third holds by the choice of theta), each
slide is ``d_i . (R^T (p_i - t) - b_i)``, and the arm follows from planar two-link IK (elbow up
and down). Fingers beyond the third add equality constraints (their residual must vanish).
When all finger lines are parallel, ``A = B = C = 0`` (:mod:`~grasp_ik_ros.robots.scara.parallel`).
(For the reference hand the three finger lines always meet in one point, so ``C = 0`` and the
two palm angles are always half a turn apart; at an abduction where ``A = B = 0`` too, every
palm angle fits, which shows up as a narrow window of valid abductions.)

So one abduction gives up to :data:`SPREAD_BRANCHES` solutions (two palm angles times two elbow
postures), the *spread branches*; each comes with a continuous *margin* (the smallest distance
to a joint limit, a finger stroke, a friction cone or the palm-angle roots' existence; >= 0
when feasible) that the scans refine edges on.

This module holds the per-robot numbers (:class:`HandConstants`) and the numpy evaluation of
many points (:class:`BatchEvaluation`, a part of
:class:`~grasp_ik_ros.robots.scara.partial_ik.ContactIK`); the same formulas for one point in
plain floats are in :mod:`grasp_ik_ros.robots.scara.single_point`. A three-finger hand's batches
go to the compiled copy of the numpy evaluation (:mod:`grasp_ik_ros.robots.scara.compiled`, the
same bits) when numba is there and ``GRASP_IK_NUMPY_SCAN`` is not set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.robots.scara.feasibility import collisions
from grasp_ik_ros.robots.scara.short_axis import all_last, any_last, min_last, sum_last

#: Largest distance (m) of a contact from its finger line accepted in a solution.
RESIDUAL_TOL = 1e-10
#: Two palm angles closer to a double root than this (in cos of their half difference) are one.
TANGENT_TOL = 1e-13
#: Largest residual (m) of a finger beyond the third (an equality constraint) accepted in a solution.
EQUALITY_TOL = 1e-9
#: Evaluations of at most this many points go through the plain-float path (numpy's overhead dominates).
SMALL_BATCH = 4
#: Spread branches per abduction: (palm-angle root 0, 1) x (elbow up, elbow down), in that order.
SPREAD_BRANCHES = 4


#: :mod:`~grasp_ik_ros.robots.scara.compiled` once :func:`compiled_kernel` has imported it.
_COMPILED = None


def compiled_kernel(ik, name: str = 'spread3'):
    """A compiled function of :mod:`~grasp_ik_ros.robots.scara.compiled` (``spread3``, ``slide3``, ...), or None.

    The module (and numba) is imported here, first when the partial IK is made (its warm-up), not
    before; the switch (:func:`~grasp_ik_ros.robots.scara.compiled.enabled`) is read on every
    call; the hand's constants are packed once per partial IK of a three-finger hand
    (``ik._packed_hand``; ``ik`` None: no hand needed).
    """
    global _COMPILED
    compiled = _COMPILED
    if compiled is None:  # (the import statement's lookup costs a microsecond a call: ~10 calls a solve)
        from grasp_ik_ros.robots.scara import compiled

        _COMPILED = compiled
    if not compiled.enabled():
        return None
    if ik is not None and ik.hand.n_fingers == 3 and getattr(ik, '_packed_hand', None) is None:
        ik._packed_hand = compiled.pack_hand(ik.hand, ik.cos_mu, ik.robot.palm_half_width)
    return getattr(compiled, name)


class HandConstants:
    """The robot's numbers as the closed form uses them: arrays for batches, plain floats for single points.

    The closed form writes joint vectors in the model's layout (arm, abduction, finger slides;
    :attr:`~grasp_ik_ros.robots.scara.model.RobotModel.layout`); the plain-float path builds
    them in that order, so other layouts are refused.

    Attributes:
        n_fingers: number of fingers.
        arm: positions of (shoulder, elbow, wrist) in ``q``; ``arm_index`` as an index array.
        abduction: position of the abduction in ``q``.
        slide_index: positions of the finger slides in ``q`` (finger order), an index array.
        wraps: (m,) True for the joints compared on the circle (the arm's).
        lower: (m,) lower joint limits.
        upper: (m,) upper joint limits.
        arm_lo: (3,) lower limits of the arm joints.
        arm_hi: (3,) upper limits of the arm joints.
        slide_lo: (n,) lower ends of the finger strokes.
        slide_hi: (n,) upper ends of the finger strokes.
        angle0: (n,) closing angles at abduction 0 (:class:`~grasp_ik_ros.robots.scara.model.Finger`).
        gain: (n,) abduction gains.
        pivot_x: (n,) pivots' x.
        pivot_y: (n,) pivots' y.
        offset_x: (n,) base offsets' x.
        offset_y: (n,) base offsets' y.
        has_offset: some finger base is off its pivot.
        cross_angle: (3,) with ``cross_gain``: ``c_i = m_{i+1} x m_{i+2} = sin(cross_angle_i + cross_gain_i * a)``
            for the first three fingers.
        cross_gain: (3,) see ``cross_angle``.
        l1: upper-arm length.
        l2: forearm length.
        palm_offset: wrist to palm frame.
        fingers_f: per finger ``(angle0, gain, pivot x, pivot y, offset x, offset y)`` in plain floats;
            likewise ``cross_angle_f``, ``cross_gain_f``, ``slide_lo_f``, ``slide_hi_f``,
            ``arm_lo_f``, ``arm_hi_f``, ``lower_f``, ``upper_f``: lists of the arrays above.
    """

    def __init__(self, robot):
        """Read the numbers of a :class:`~grasp_ik_ros.robots.scara.model.RobotModel`."""
        layout = robot.layout
        n = robot.n_fingers
        if layout.arm != (0, 1, 2) or layout.abduction != 3 or layout.slides != tuple(range(4, 4 + n)):
            raise RobotDescriptionError(
                f'the closed-form IK needs the joints in the order arm, abduction, finger slides; '
                f'{robot.name} has {list(robot.joint_names)}')
        fs = robot.fingers
        lower, upper = robot.lower, robot.upper
        self.n_fingers = n
        self.arm, self.abduction, self.wraps = layout.arm, layout.abduction, layout.wraps
        self.arm_index, self.slide_index = np.array(layout.arm), np.array(layout.slides)
        self.slide_lo, self.slide_hi = lower[self.slide_index], upper[self.slide_index]
        self.arm_lo, self.arm_hi = lower[self.arm_index], upper[self.arm_index]
        self.lower, self.upper = lower, upper
        self.angle0 = np.array([f.angle0 for f in fs])
        self.gain = np.array([f.abduction_gain for f in fs])
        self.pivot_x = np.array([f.pivot[0] for f in fs])
        self.pivot_y = np.array([f.pivot[1] for f in fs])
        self.offset_x = np.array([f.offset[0] for f in fs])
        self.offset_y = np.array([f.offset[1] for f in fs])
        self.has_offset = bool(np.any(self.offset_x != 0) or np.any(self.offset_y != 0))
        # c_i = m_{i+1} x m_{i+2} = sin(phi_{i+2} - phi_{i+1}) for the first three fingers
        nxt, nxt2 = np.array([1, 2, 0]), np.array([2, 0, 1])
        self.cross_angle = self.angle0[nxt2] - self.angle0[nxt]
        self.cross_gain = self.gain[nxt2] - self.gain[nxt]
        self.l1, self.l2 = (float(v) for v in robot.link_lengths)
        self.palm_offset = float(robot.palm_offset)
        # plain-float copies for the single-point evaluation
        self.fingers_f = [(f.angle0, f.abduction_gain, f.pivot[0], f.pivot[1], f.offset[0], f.offset[1]) for f in fs]
        self.cross_angle_f, self.cross_gain_f = self.cross_angle.tolist(), self.cross_gain.tolist()
        self.slide_lo_f, self.slide_hi_f = self.slide_lo.tolist(), self.slide_hi.tolist()
        self.arm_lo_f, self.arm_hi_f = self.arm_lo.tolist(), self.arm_hi.tolist()
        self.lower_f, self.upper_f = lower.tolist(), upper.tolist()


@dataclass
class Evaluation:
    """Evaluation of a branch family at parameters lam (K,); last axis = branch.

    Attributes:
        q: (K, B, m) joint vectors (None when not asked for).
        margin: (K, B) continuous constraint margin (>= 0 feasible), -inf where undefined.
        ok: (K, B) fully feasible (collisions and equality residuals included).
        theta: (K, B) palm angle of each branch.
        extra: (K, B, n-3) residuals of the fingers beyond the third (NaN: undefined), or None.
    """

    q: np.ndarray | None
    margin: np.ndarray
    ok: np.ndarray
    theta: np.ndarray | None = None
    extra: np.ndarray | None = None


class BatchEvaluation:
    """The spread branches at many abductions with numpy (a part of ``ContactIK``).

    Reads the :class:`~grasp_ik_ros.robots.scara.partial_ik.ContactIK` state: ``hand``,
    ``robot``, ``ik``, the contacts per assignment row ``_CX, _CY, _NX, _NY`` (relative to
    their centroid ``_ox, _oy``), ``contour`` and ``_poly``; counts ``evaluations``.
    """

    def _lines(self, a):
        """Finger lines at abduction values a (K,): base and direction components, each (K, n).

        For a hand without base offsets the bases are the pivots at every abduction and come as the
        (n,) pivot arrays themselves (they broadcast against the (K, n) directions alike).
        """
        a = np.asarray(a, dtype=float).reshape(-1, 1)
        ang = self.hand.angle0 + self.hand.gain * a
        dx, dy = np.cos(ang), np.sin(ang)
        if self.hand.has_offset:
            rot = self.hand.gain * a
            cr, sr = np.cos(rot), np.sin(rot)
            bx = self.hand.pivot_x + cr * self.hand.offset_x - sr * self.hand.offset_y
            by = self.hand.pivot_y + sr * self.hand.offset_x + cr * self.hand.offset_y
        else:
            bx, by = self.hand.pivot_x, self.hand.pivot_y
        return bx, by, dx, dy

    def _finish(self, rows, a, lines, theta, tx, ty, exist_margin, extra_ok, dw=None, aux=None, want_q=True):
        """From palm poses (K, R) to joint vectors, margins and feasibility of (K, R*2) branches.

        ``tx, ty`` are relative to the contacts' centroid (``self._ox, self._oy``), like ``self._CX``;
        ``dw`` optionally gives the world closing directions (K, R, n) and ``aux`` the palm
        angle's cos and sin (K, R) and the contacts (K, n) already computed; without ``want_q``
        the joint vectors are left out (``q`` is None).
        """
        self.evaluations += 1
        r = self.robot
        bx, by, dx, dy = lines
        kk, nr = theta.shape
        if aux is None:
            ct, st = np.cos(theta), np.sin(theta)
            cx, cy = self._CX[rows][:, None, :], self._CY[rows][:, None, :]
        else:
            ct, st, cx, cy = aux
            cx, cy = cx[:, None, :], cy[:, None, :]
        if dw is None:
            ct3, st3 = ct[..., None], st[..., None]
            dx3, dy3 = dx[:, None, :], dy[:, None, :]
            dwx = ct3 * dx3 - st3 * dy3  # world closing directions (K,R,n)
            dwy = st3 * dx3 + ct3 * dy3
        else:
            dwx, dwy = dw
        db = (dx * bx + dy * by)[:, None, :]
        slides = dwx * (cx - tx[..., None]) + dwy * (cy - ty[..., None]) - db  # (K,R,n)
        m_sl = min_last(np.minimum(slides - self.hand.slide_lo, self.hand.slide_hi - slides))
        m_fr = min_last(-(dwx * self._NX[rows][:, None, :] + dwy * self._NY[rows][:, None, :])) - self.ik.cos_mu
        m_hand = np.minimum(np.minimum(m_sl, m_fr), exist_margin)
        m_hand[~np.isfinite(m_hand)] = -np.inf
        # arm: wrist point, two postures (index 0 elbow up: elbow < 0), only where the hand
        # is feasible or nearly so (elsewhere the hand's margin already says infeasible)
        flat = m_hand.reshape(-1)
        near = np.nonzero(flat > -0.05)[0]
        if want_q:
            q = np.empty((kk * nr, 2, len(r.joints)))
            q[:, :, self.hand.arm_index] = np.nan
        margin = np.empty((kk * nr, 2))
        margin[:, 0] = flat
        margin[:, 1] = flat
        if len(near):
            l1, l2 = r.link_lengths
            cn, sn_, th = ct.reshape(-1)[near], st.reshape(-1)[near], theta.reshape(-1)[near]
            wx = tx.reshape(-1)[near] + (self._ox - r.palm_offset * cn)
            wy = ty.reshape(-1)[near] + (self._oy - r.palm_offset * sn_)
            ce = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
            m_reach = 1.0 - np.abs(ce)
            e = np.arccos(np.clip(ce, -1.0, 1.0))
            base_ang = np.arctan2(wy, wx)
            off = np.arctan2(l2 * np.sin(e), l1 + l2 * np.cos(e))
            two_pi = 2.0 * np.pi
            lo, hi = self.hand.arm_lo, self.hand.arm_hi
            i_sh, i_el, i_wr = self.hand.arm
            hr = np.minimum(flat[near], m_reach)
            for p, (s_, e_) in enumerate(((base_ang + off, -e), (base_ang - off, e))):
                s_ = (s_ + np.pi) % two_pi - np.pi
                w_ = (th - s_ - e_ + np.pi) % two_pi - np.pi
                m_arm = np.minimum(np.minimum(np.minimum(s_ - lo[0], hi[0] - s_), np.minimum(e_ - lo[1], hi[1] - e_)),
                                   np.minimum(w_ - lo[2], hi[2] - w_))
                margin[near, p] = np.minimum(hr, m_arm)
                if want_q:
                    q[near, p, i_sh] = s_
                    q[near, p, i_el] = e_
                    q[near, p, i_wr] = w_
        margin = margin.reshape(kk, nr, 2)
        ok = (margin >= -1e-12) & extra_ok[..., None]
        if self.contour is not None and ok.any():
            hand_ok = any_last(ok).reshape(-1)
            sel = np.nonzero(hand_ok)[0]
            ks = sel // nr
            cs, sn = ct.reshape(-1)[sel][:, None], st.reshape(-1)[sel][:, None]
            if self.hand.has_offset:
                b_x, b_y = bx[ks], by[ks]
            else:  # the bases are the pivots at every abduction (no gather of the broadcast rows)
                b_x, b_y = self.hand.pivot_x, self.hand.pivot_y
            t_x, t_y = tx.reshape(-1)[sel][:, None] + self._ox, ty.reshape(-1)[sel][:, None] + self._oy
            bwx = cs * b_x - sn * b_y + t_x
            bwy = sn * b_x + cs * b_y + t_y
            dwx_ = dwx.reshape(-1, dwx.shape[-1])[sel]
            dwy_ = dwy.reshape(-1, dwy.shape[-1])[sel]
            sl = slides.reshape(-1, slides.shape[-1])[sel]
            bw = np.stack([bwx, bwy], axis=-1)
            dwv = np.stack([dwx_, dwy_], axis=-1)
            tips = bw + sl[..., None] * dwv
            palm = np.stack([t_x[:, 0], t_y[:, 0], theta.reshape(-1)[sel]], axis=-1)
            hit = collisions(r.palm_half_width, bw, tips, dwv, palm, self._poly)
            free = np.ones(kk * nr, dtype=bool)
            free[sel] = ~hit
            ok &= free.reshape(kk, nr)[..., None]
        ok = ok.reshape(kk, nr * 2)
        if not want_q:
            return Evaluation(None, margin.reshape(kk, nr * 2), ok, np.repeat(theta, 2, axis=1))
        q[:, :, self.hand.abduction] = np.repeat(np.asarray(a, dtype=float).reshape(-1), nr)[:, None]
        q[:, :, self.hand.slide_index] = slides.reshape(kk * nr, 1, -1)
        q = q.reshape(kk, nr * 2, -1)
        if ok.any():  # feasible within the 1e-12 margin tolerance: report values inside the limits
            q[ok] = np.clip(q[ok], self.hand.lower, self.hand.upper)
        return Evaluation(q, margin.reshape(kk, nr * 2), ok, np.repeat(theta, 2, axis=1))

    def _spread_core(self, a, rows):
        """Palm poses of the spread branches at abduction values a (K,) for assignment rows (K,).

        Numerics: the cross products of the finger normals come from angle differences (exact
        near parallel fingers), the contacts are taken relative to their centroid, and the palm
        position solves the two best-conditioned finger equations (Cramer; the third equation
        holds by the choice of the palm angle, its residual is returned as a check).

        Returns:
            (a, lines, theta (K,2), tx, ty (K,2), exist margin (K,2), residuals (K,2,n), world
            closing directions (dwx, dwy) each (K,2,n)).
        """
        a = np.asarray(a, dtype=float).reshape(-1)
        kk = len(a)
        n = self.hand.n_fingers
        lines = self._lines(a)
        bx, by, dx, dy = lines
        mx = -dy
        kv = mx * bx + dx * by  # (K,n)
        cx, cy = self._CX[rows], self._CY[rows]
        al = mx * cx + dx * cy
        be = mx * cy - dx * cx
        cc = np.sin(self.hand.cross_angle + self.hand.cross_gain * a[:, None])  # (K,3): c_i = m_{i+1} x m_{i+2}
        if n > 3:
            al, be, kv3 = al[:, :3], be[:, :3], kv[:, :3]
        else:
            kv3 = kv
        A = sum_last(cc * al)  # c0 al0 + c1 al1 + c2 al2, summed in that order
        B = sum_last(cc * be)
        C = -sum_last(cc * kv3)
        rho = np.hypot(A, B)
        acc = np.abs(cc)
        piv = np.argmax(acc, axis=1)  # the finger whose equation is implied by the other two
        ar = np.arange(kk)
        scale = acc[ar, piv]
        det = cc[ar, piv][:, None]
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            ratio = -C / rho
            exist = (rho - np.abs(C)) / rho
            exist[~(scale > 1e-9)] = -np.inf
            phi0 = np.arctan2(B, A)
            ratio = np.clip(ratio, -1.0, 1.0)
            dth = np.arccos(ratio)
            # tangent case: the two palm angles coincide (within rounding of the root)
            dth[ratio >= 1.0 - TANGENT_TOL] = 0.0
            dth[ratio <= TANGENT_TOL - 1.0] = np.pi
            theta = np.empty((kk, 2))
            theta[:, 0] = phi0 + dth
            theta[:, 1] = phi0 - dth
            ct2, st2 = np.cos(theta), np.sin(theta)
            ct, st = ct2[..., None], st2[..., None]
            dx3, dy3 = dx[:, None, :], dy[:, None, :]
            ux = -(ct * dy3 + st * dx3)  # R(theta) m_i (K,2,n)
            uy = ct * dx3 - st * dy3  # = the world closing direction's x; its y is -ux
            rhs = ux * cx[:, None, :] + uy * cy[:, None, :] - kv[:, None, :]
            base = (ar * (2 * n))[:, None] + np.array([0, n])
            ij = base + ((piv + 1) % 3)[:, None]
            ik = base + ((piv + 2) % 3)[:, None]
            uxf, uyf, rf = ux.reshape(-1), uy.reshape(-1), rhs.reshape(-1)
            ujx, ujy, rj = uxf[ij], uyf[ij], rf[ij]
            ukx, uky, rk = uxf[ik], uyf[ik], rf[ik]
            tx = (rj * uky - rk * ujy) / det
            ty = (ujx * rk - ukx * rj) / det
            resid = ux * tx[..., None] + uy * ty[..., None] - rhs  # (K,2,n)
        good = np.isfinite(tx) & np.isfinite(ty) & (scale > 1e-9)[:, None]
        exist_m = np.where(good, exist[:, None], -np.inf)
        if not good.all():
            tx = np.where(good, tx, 0.0)
            ty = np.where(good, ty, 0.0)
            resid[~good] = np.inf
        resid[~np.isfinite(resid)] = np.inf
        return a, lines, theta, tx, ty, exist_m, resid, (uy, -ux), (ct2, st2, cx, cy)

    def _spread_eval(self, lam, rows, want_q: bool = True):
        """The spread branches at abductions lam (K,) of assignment rows (K,) (``want_q``: joint vectors too)."""
        lam = np.asarray(lam, dtype=float).reshape(-1)
        if len(lam) <= SMALL_BATCH:
            return self._points_eval(lam, rows)
        if self.hand.n_fingers == 3:
            kernel = compiled_kernel(self.ik)
            if kernel is not None:
                self.evaluations += 1
                if type(rows) is not np.ndarray or rows.shape != lam.shape:  # (the kernel only reads them)
                    rows = np.broadcast_to(rows, lam.shape)
                q, margin, ok, theta = kernel(lam, rows, self._CX, self._CY, self._NX,
                                              self._NY, self.ik._packed_hand, self._ox, self._oy, self.hand.lower,
                                              self.hand.upper, self._poly, want_q)
                return Evaluation(q, margin, ok, theta)
        a, lines, theta, tx, ty, exist_m, resid, dw, aux = self._spread_core(lam, rows)
        if resid.shape[-1] <= 3:
            extra_ok = all_last(np.abs(resid) <= RESIDUAL_TOL)
            return self._finish(rows, a, lines, theta, tx, ty, exist_m, extra_ok, dw, aux, want_q)
        extra_ok = all_last(np.abs(resid[..., :3]) <= RESIDUAL_TOL) & all_last(np.abs(resid[..., 3:]) <= EQUALITY_TOL)
        ev = self._finish(rows, a, lines, theta, tx, ty, exist_m, extra_ok, dw, aux, want_q)
        extra = np.where((np.isfinite(exist_m) & (exist_m >= -1e-12))[..., None], resid[..., 3:], np.nan)
        ev.extra = np.repeat(extra, 2, axis=1)
        return ev

    def _spread_residual(self, lam, rows):
        """Residuals (K, 2, n-3) of the fingers beyond the third on each palm-angle root (NaN: undefined)."""
        _, _, _, _, _, exist_m, resid, _, _ = self._spread_core(lam, rows)
        self.evaluations += 1
        return np.where((np.isfinite(exist_m) & (exist_m >= -1e-12))[..., None], resid[..., 3:], np.nan)
