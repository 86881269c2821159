"""The Levenberg-Marquardt completion compiled with numba: one call per batch, every row to the end.

:func:`~grasp_ik_ros.robots.urdf.completion.complete` in numpy runs each iteration as a dozen
batched numpy calls over the rows still going; at the batch sizes of the partial IK (tens of rows,
8-22 joints) the per-call cost of numpy, not the arithmetic, is most of the time (a Panda solve
makes ~170 such iterations). This module runs the same algorithm row by row in compiled code:
the forward kinematics, the analytic Jacobian, the friction-cone rows, the damped least-squares
step (a Cholesky solve of ``J J^T + lambda I``), the active set of joints on a limit, the damping
schedule and the stall test are those of the numpy version, statement for statement, so a row
takes the same steps (to rounding: the sums run in another order).

numba is optional: :func:`kernel_for` returns None when it is not importable or when the
environment variable ``GRASP_IK_NUMPY_COMPLETION`` is set (non-empty, not ``0``), and the numpy
path runs. Compiled functions are cached on disk (``cache=True``: the first process compiles
them, about 5 s; later ones load them).
"""

from __future__ import annotations

import os

import numpy as np

from grasp_ik_ros.robots.arrays import writable as _writable

try:  # optional: the numpy path is the fallback
    import numba
except ImportError:  # pragma: no cover - exercised where numba is absent
    numba = None

#: Set (non-empty, not "0") to use the numpy completion even where numba is installed.
NUMPY_SWITCH = 'GRASP_IK_NUMPY_COMPLETION'


def enabled() -> bool:
    """True when the compiled completion is used (numba importable, not switched off)."""
    flag = os.environ.get(NUMPY_SWITCH, '')
    return numba is not None and flag in ('', '0')


if numba is not None:
    _jit = numba.njit(cache=True, nogil=True, fastmath=False)
    #: the helpers of the loops below, inlined into them in numba's IR: called as functions, each call passed the
    #: model's tuple of 17 arrays (their reference counts taken and dropped), ~45 % of a completion's time
    _inline = numba.njit(cache=True, nogil=True, fastmath=False, inline='always')

    @_inline
    def _frame_pose(f, value, model, rot, pos, local, shift):
        """Frame f's pose from its parent's (``pose[f] = pose[parent] @ local``), its joint at ``value``."""
        parent, gain, offset, rot_a, rot_s, rot_c, trans, slide = (model[0], model[2], model[3], model[4], model[5],
                                                                    model[6], model[7], model[8])
        theta = gain[f] * value + offset[f]
        s = np.sin(theta)
        c1 = 1.0 - np.cos(theta)
        p = parent[f]
        for k in range(3):
            for j in range(3):
                local[k, j] = rot_a[f, k, j] + s * rot_s[f, k, j] + c1 * rot_c[f, k, j]
            shift[k] = trans[f, k] + theta * slide[f, k]
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for k in range(3):
                    acc += rot[p, i, k] * local[k, j]
                rot[f, i, j] = acc
        for i in range(3):
            acc = pos[p, i]
            for k in range(3):
                acc += rot[p, i, k] * shift[k]
            pos[f, i] = acc

    @_inline
    def _forward(q, targets, inward, cos_mu, model, weight, margin, rot, pos, pts, dirs, r, moving, every, local,
                 shift):
        """The frames, contact points, pad directions and residual r (rows: x of every contact, y, z, friction).

        ``model``: the model's arrays (:attr:`CompiledCompletion.model`). Returns (pos_err, cone_ok).
        ``rot`` (F + 1, 3, 3) and ``pos`` (F + 1, 3) are work arrays (slot F: the base frame), ``pts`` and
        ``dirs`` (n, 3) too (:func:`_jacobian` reads them); ``local`` (3, 3) and ``shift`` (3,) are scratch.
        Unless ``every``, only the frames flagged ``moving`` (a free joint at or above them) are computed: the
        others keep the values of the row's last call.
        """
        (parent, leader, gain, offset, rot_a, rot_s, rot_c, trans, slide, axis, revolute, tip_slot, tip_off, tip_nrm,
         padded, pair_tip, pair_frame) = model
        nf = parent.shape[0]
        n = tip_slot.shape[0]
        for f in range(nf):
            if every or moving[f]:
                _frame_pose(f, q[leader[f]], model, rot, pos, local, shift)
        pos_err = 0.0
        for t in range(n):
            sl = tip_slot[t]
            for i in range(3):
                acc = pos[sl, i]
                accd = 0.0
                for k in range(3):
                    acc += rot[sl, i, k] * tip_off[t, k]
                    accd += rot[sl, i, k] * tip_nrm[t, k]
                pts[t, i] = acc
                dirs[t, i] = accd
                d = acc - targets[t, i]
                r[i * n + t] = d
                if abs(d) > pos_err:
                    pos_err = abs(d)
        cone_ok = True
        for a in range(padded.shape[0]):
            t = padded[a]
            gval = dirs[t, 0] * inward[t, 0] + dirs[t, 1] * inward[t, 1] + dirs[t, 2] * inward[t, 2] - cos_mu
            if gval < 0.0:
                cone_ok = False
            r[3 * n + a] = weight * (gval - margin) if gval < margin else 0.0
        return pos_err, cone_ok

    @_inline
    def _jacobian(col_of, inward, cos_mu, model, weight, margin, rot, pos, pts, dirs, jac):
        """The Jacobian jac of the residual :func:`_forward` computed last into ``rot``, ``pos``, ``pts``, ``dirs``."""
        (parent, leader, gain, offset, rot_a, rot_s, rot_c, trans, slide, axis, revolute, tip_slot, tip_off, tip_nrm,
         padded, pair_tip, pair_frame) = model
        n = tip_slot.shape[0]
        for a in range(jac.shape[0]):
            for b in range(jac.shape[1]):
                jac[a, b] = 0.0
        # position Jacobian, (contact, moving ancestor) pairs summed into the free joints
        for e in range(pair_tip.shape[0]):
            t = pair_tip[e]
            f = pair_frame[e]
            col = col_of[leader[f]]
            if col < 0:
                continue
            zx = rot[f, 0, 0] * axis[f, 0] + rot[f, 0, 1] * axis[f, 1] + rot[f, 0, 2] * axis[f, 2]
            zy = rot[f, 1, 0] * axis[f, 0] + rot[f, 1, 1] * axis[f, 1] + rot[f, 1, 2] * axis[f, 2]
            zz = rot[f, 2, 0] * axis[f, 0] + rot[f, 2, 1] * axis[f, 1] + rot[f, 2, 2] * axis[f, 2]
            g = gain[f]
            if revolute[f]:
                lx = pts[t, 0] - pos[f, 0]
                ly = pts[t, 1] - pos[f, 1]
                lz = pts[t, 2] - pos[f, 2]
                jac[t, col] += g * (zy * lz - zz * ly)
                jac[n + t, col] += g * (zz * lx - zx * lz)
                jac[2 * n + t, col] += g * (zx * ly - zy * lx)
            else:
                jac[t, col] += g * zx
                jac[n + t, col] += g * zy
                jac[2 * n + t, col] += g * zz
        for a in range(padded.shape[0]):
            t = padded[a]
            gval = dirs[t, 0] * inward[t, 0] + dirs[t, 1] * inward[t, 1] + dirs[t, 2] * inward[t, 2] - cos_mu
            if gval < margin:
                row = 3 * n + a
                # d (d . w) / dq = z . (d x w) for revolute ancestors
                cx = dirs[t, 1] * inward[t, 2] - dirs[t, 2] * inward[t, 1]
                cy = dirs[t, 2] * inward[t, 0] - dirs[t, 0] * inward[t, 2]
                cz = dirs[t, 0] * inward[t, 1] - dirs[t, 1] * inward[t, 0]
                for e in range(pair_tip.shape[0]):
                    if pair_tip[e] != t:
                        continue
                    f = pair_frame[e]
                    col = col_of[leader[f]]
                    if col < 0 or not revolute[f]:
                        continue
                    zx = rot[f, 0, 0] * axis[f, 0] + rot[f, 0, 1] * axis[f, 1] + rot[f, 0, 2] * axis[f, 2]
                    zy = rot[f, 1, 0] * axis[f, 0] + rot[f, 1, 1] * axis[f, 1] + rot[f, 1, 2] * axis[f, 2]
                    zz = rot[f, 2, 0] * axis[f, 0] + rot[f, 2, 1] * axis[f, 1] + rot[f, 2, 2] * axis[f, 2]
                    jac[row, col] += weight * gain[f] * (zx * cx + zy * cy + zz * cz)

    @_inline
    def _dls(jac, r, lam, blocked, use_blocked, a, y, step):
        """``step = J^T (J J^T + lam I)^-1 (-r)`` by Cholesky (columns in ``blocked`` left out when asked)."""
        rows, nfree = jac.shape
        for i in range(rows):
            for j in range(i + 1):
                acc = 0.0
                for k in range(nfree):
                    if use_blocked and blocked[k]:
                        continue
                    acc += jac[i, k] * jac[j, k]
                a[i, j] = acc
            a[i, i] += lam
        # Cholesky: a = L L^T in the lower triangle
        for j in range(rows):
            d = a[j, j]
            for k in range(j):
                d -= a[j, k] * a[j, k]
            d = np.sqrt(d)
            a[j, j] = d
            for i in range(j + 1, rows):
                acc = a[i, j]
                for k in range(j):
                    acc -= a[i, k] * a[j, k]
                a[i, j] = acc / d
        for i in range(rows):  # L z = -r
            acc = -r[i]
            for k in range(i):
                acc -= a[i, k] * y[k]
            y[i] = acc / a[i, i]
        for i in range(rows - 1, -1, -1):  # L^T y = z
            acc = y[i]
            for k in range(i + 1, rows):
                acc -= a[k, i] * y[k]
            y[i] = acc / a[i, i]
        for k in range(nfree):
            if use_blocked and blocked[k]:
                step[k] = 0.0
                continue
            acc = 0.0
            for i in range(rows):
                acc += jac[i, k] * y[i]
            step[k] = acc

    @_jit
    def _complete(q, free_idx, lower, upper, targets, inward, cos_mu, model, iterations, tolerance, damping, weight,
                  margin, stall_iterations, stall_ratio, factors, converged):
        """Complete every row of ``q`` in place (see the numpy ``complete``); returns the evaluations."""
        parent, tip_slot, padded = model[0], model[11], model[14]
        nb, m = q.shape
        nf = parent.shape[0]
        n = tip_slot.shape[0]
        nfree = free_idx.shape[0]
        rows = 3 * n + padded.shape[0]
        tries = factors.shape[0]
        col_of = np.full(m, -1, dtype=np.int64)
        for j in range(nfree):
            col_of[free_idx[j]] = j
        leader = model[1]
        moving = np.zeros(nf, dtype=np.bool_)  # a free joint moves the frame (frames come after their parents)
        for f in range(nf):
            moving[f] = col_of[leader[f]] >= 0 or (parent[f] < nf and moving[parent[f]])
        rot = np.zeros((nf + 1, 3, 3))
        pos = np.zeros((nf + 1, 3))
        for i in range(3):
            rot[nf, i, i] = 1.0
        pts = np.empty((n, 3))
        dirs = np.empty((n, 3))
        local = np.empty((3, 3))
        shift = np.empty(3)
        # the frames of the best trial of an iteration when it was not the last one tried (several damping factors)
        rot_best = np.empty((nf + 1, 3, 3))
        pos_best = np.empty((nf + 1, 3))
        pts_best = np.empty((n, 3))
        dirs_best = np.empty((n, 3))
        r = np.empty(rows)
        jac = np.empty((rows, nfree))
        r_t = np.empty(rows)
        r_best = np.empty(rows)
        q_t = np.empty(m)
        q_best = np.empty(m)
        a = np.empty((rows, rows))
        y = np.empty(rows)
        step = np.empty(nfree)
        blocked = np.zeros(nfree, dtype=np.bool_)
        evaluations = 0
        for b in range(nb):
            qb = q[b]
            for j in range(m):
                qb[j] = min(max(qb[j], lower[j]), upper[j])
            tg = targets[b]
            inw = inward[b]
            pos_err, cone_ok = _forward(qb, tg, inw, cos_mu, model, weight, margin, rot, pos, pts, dirs, r, moving,
                                        True, local, shift)
            evaluations += 1
            # the Jacobian of the current row is computed when a step needs it (not for the last accepted one, nor for
            # rejected trials): the frames of the current row are in rot, pos, pts, dirs until then
            stale = True
            err = 0.0
            for i in range(rows):
                err += r[i] * r[i]
            scale = 1.0
            best_ref = err
            since = 0
            for _it in range(iterations + 1):
                if pos_err <= tolerance and cone_ok:
                    converged[b] = True
                    break
                if since >= stall_iterations or scale > 1e6:
                    break
                if stale:
                    _jacobian(col_of, inw, cos_mu, model, weight, margin, rot, pos, pts, dirs, jac)
                    stale = False
                base = scale * (err + damping)
                best_err = np.inf
                best_copied = False
                pick = -1
                best_pe = 0.0
                best_co = False
                for fi in range(tries):
                    lam = factors[fi] * base
                    _dls(jac, r, lam, blocked, False, a, y, step)
                    again = False
                    for j in range(nfree):
                        jj = free_idx[j]
                        v = qb[jj]
                        blk = (v <= lower[jj] + 1e-12 and step[j] < 0.0) or \
                            (v >= upper[jj] - 1e-12 and step[j] > 0.0)
                        blocked[j] = blk
                        if blk:
                            again = True
                    if again:
                        _dls(jac, r, lam, blocked, True, a, y, step)
                    for j in range(m):
                        q_t[j] = qb[j]
                    for j in range(nfree):
                        jj = free_idx[j]
                        q_t[jj] = min(max(qb[jj] + step[j], lower[jj]), upper[jj])
                    pe, co = _forward(q_t, tg, inw, cos_mu, model, weight, margin, rot, pos, pts, dirs, r_t, moving,
                                      False, local, shift)
                    evaluations += 1
                    e = 0.0
                    for i in range(rows):
                        e += r_t[i] * r_t[i]
                    if e < best_err:
                        best_err, pick, best_pe, best_co = e, fi, pe, co
                        q_best[:] = q_t
                        r_best[:] = r_t
                        best_copied = fi < tries - 1
                        if best_copied:
                            rot_best[:] = rot
                            pos_best[:] = pos
                            pts_best[:] = pts
                            dirs_best[:] = dirs
                if best_err < err:
                    qb[:] = q_best
                    r[:] = r_best
                    if best_copied:
                        rot[:] = rot_best
                        pos[:] = pos_best
                        pts[:] = pts_best
                        dirs[:] = dirs_best
                    stale = True
                    pos_err, cone_ok, err = best_pe, best_co, best_err
                    scale = max(scale * factors[pick] * 0.1, 1.0)
                else:
                    scale = scale * factors[tries - 1] * 10.0
                if err < stall_ratio * best_ref:
                    best_ref = err
                    since = 0
                else:
                    since += 1
        return evaluations


    @_jit
    def _contact_kinematics(q, model, col_of, jacobian, points, dirs, jac, z):
        """Contact points, pad directions and (when ``jacobian``) the points' Jacobian of every row of ``q``.

        ``points``, ``dirs`` (B, n, 3); ``jac`` (B, 3, n, f) component-major, columns ``col_of`` (-1: not a free
        joint); ``z`` (B, P, 3) the world axes of the (contact, moving ancestor) pairs' frames. Filled in place.
        """
        (parent, leader, gain, offset, rot_a, rot_s, rot_c, trans, slide, axis, revolute, tip_slot, tip_off, tip_nrm,
         padded, pair_tip, pair_frame) = model
        nf = parent.shape[0]
        n = tip_slot.shape[0]
        nb = q.shape[0]
        rot = np.zeros((nf + 1, 3, 3))
        pos = np.zeros((nf + 1, 3))
        for i in range(3):
            rot[nf, i, i] = 1.0
        local = np.empty((3, 3))
        shift = np.empty(3)
        for b in range(nb):
            for f in range(nf):
                _frame_pose(f, q[b, leader[f]], model, rot, pos, local, shift)
            for t in range(n):
                sl = tip_slot[t]
                for i in range(3):
                    acc = pos[sl, i]
                    accd = 0.0
                    for k in range(3):
                        acc += rot[sl, i, k] * tip_off[t, k]
                        accd += rot[sl, i, k] * tip_nrm[t, k]
                    points[b, t, i] = acc
                    dirs[b, t, i] = accd
            if not jacobian:
                continue
            for e in range(pair_tip.shape[0]):
                t = pair_tip[e]
                f = pair_frame[e]
                zx = rot[f, 0, 0] * axis[f, 0] + rot[f, 0, 1] * axis[f, 1] + rot[f, 0, 2] * axis[f, 2]
                zy = rot[f, 1, 0] * axis[f, 0] + rot[f, 1, 1] * axis[f, 1] + rot[f, 1, 2] * axis[f, 2]
                zz = rot[f, 2, 0] * axis[f, 0] + rot[f, 2, 1] * axis[f, 1] + rot[f, 2, 2] * axis[f, 2]
                z[b, e, 0] = zx
                z[b, e, 1] = zy
                z[b, e, 2] = zz
                col = col_of[leader[f]]
                if col < 0:
                    continue
                g = gain[f]
                if revolute[f]:
                    lx = points[b, t, 0] - pos[f, 0]
                    ly = points[b, t, 1] - pos[f, 1]
                    lz = points[b, t, 2] - pos[f, 2]
                    jac[b, 0, t, col] += g * (zy * lz - zz * ly)
                    jac[b, 1, t, col] += g * (zz * lx - zx * lz)
                    jac[b, 2, t, col] += g * (zx * ly - zy * lx)
                else:
                    jac[b, 0, t, col] += g * zx
                    jac[b, 1, t, col] += g * zy
                    jac[b, 2, t, col] += g * zz


class CompiledCompletion:
    """The compiled completion of one :class:`~grasp_ik_ros.robots.urdf.kinematics.KinematicModel`."""

    def __init__(self, model):
        def arr(x, dtype=float):
            return np.ascontiguousarray(x, dtype=dtype)

        nf = len(model.frame_names)
        self.lower, self.upper = arr(model.lower), arr(model.upper)
        self._columns: dict = {}
        #: the arrays ``_forward`` and ``_jacobian`` unpack: parent slots, leaders, gains, offsets, the rotation terms,
        #: translations, slides, axes, revolute flags, tip slots, offsets and normals, padded contacts, pairs
        self.model = (
            arr(np.where(model.frame_parent < 0, nf, model.frame_parent), np.int64), arr(model.frame_leader, np.int64),
            arr(model.frame_gain), arr(model.frame_offset), arr(model._rot_a), arr(model._rot_s), arr(model._rot_c),
            arr(model.frame_translations), arr(model._slide), arr(model._axis_joint),
            arr(model.frame_revolute, np.bool_), arr(model._tip_slot, np.int64), arr(model.tip_offsets),
            arr(model._tip_normal), arr(np.nonzero(model.padded)[0], np.int64), arr(model._pair_tip, np.int64),
            arr(model._pair_frame, np.int64))

    def __call__(self, start, free, targets, settings) -> tuple[np.ndarray, np.ndarray, int]:
        """(q, converged, evaluations) as :func:`~grasp_ik_ros.robots.urdf.completion.complete` returns them."""
        q = np.array(start, dtype=float, order='C')
        b = q.shape[0]
        converged = np.zeros(b, dtype=np.bool_)
        free_idx = np.nonzero(np.asarray(free, dtype=bool))[0].astype(np.int64)
        s = settings
        evaluations = _complete(
            q, free_idx, self.lower, self.upper, _writable(targets.points), _writable(targets.inward),
            float(targets.cos_mu), self.model,
            int(s.iterations), float(s.tolerance), float(s.damping), float(s.friction_weight),
            float(s.friction_margin), int(s.stall_iterations), float(s.stall_ratio),
            np.asarray(s.damping_factors, dtype=float), converged)
        return q, converged, int(evaluations)

    def contact_kinematics(self, q, jacobian: bool, free) -> tuple:
        """``(points, directions, jacobian_cm or None, pair axes or None)`` of (B, m) rows, compiled.

        What :meth:`~grasp_ik_ros.robots.urdf.kinematics.KinematicModel.evaluate` computes in numpy, to rounding
        (the same products summed in another order).
        """
        q = np.ascontiguousarray(q, dtype=float)
        b, m = q.shape
        n = self.model[11].shape[0]
        key = None if free is None else np.asarray(free, dtype=bool).tobytes()
        columns = self._columns.get(key)
        if columns is None:  # each joint's Jacobian column (-1: not differentiated), per mask
            free = np.ones(m, dtype=bool) if free is None else np.asarray(free, dtype=bool)
            col_of = np.where(free, np.cumsum(free) - 1, -1).astype(np.int64)
            columns = self._columns[key] = (col_of, int(free.sum()))
        col_of, nfree = columns
        points, dirs = np.empty((b, n, 3)), np.empty((b, n, 3))
        jac = np.zeros((b, 3, n, nfree) if jacobian else (0, 3, n, nfree))
        z = np.empty((b, self.model[15].shape[0], 3) if jacobian else (0, 0, 3))
        _contact_kinematics(q, self.model, col_of, bool(jacobian), points, dirs, jac, z)
        return points, dirs, (jac if jacobian else None), (z if jacobian else None)


def kernel_for(model) -> CompiledCompletion | None:
    """The model's compiled completion (built once per model), or None where it is not :func:`enabled`."""
    if not enabled():
        return None
    kernel = getattr(model, '_compiled_completion', None)
    if kernel is None:
        kernel = CompiledCompletion(model)
        model._compiled_completion = kernel
    return kernel
