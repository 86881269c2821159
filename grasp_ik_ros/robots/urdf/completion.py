"""Numeric completions: joint vectors that put every contact point on its target, batched.

:func:`complete` solves, for B starting configurations at once, ``points(q) = targets`` over the
free joints (the others stay as given) with

* **Levenberg-Marquardt** in the damped least-squares form ``dq = J^T (J J^T + lambda I)^-1 (-r)``
  with ``lambda = scale * (|r|^2 + damping)`` (Sugihara's choice: Gauss-Newton near a solution,
  steepest descent far from it); each iteration tries several scales at once (one batched
  evaluation: numpy's per-call cost dominates at these sizes) and keeps the best step, so an
  iteration is never wasted on a rejected step;
* **joint limits** by projection, with the joints that sit on a limit and whose step points
  beyond it taken out of the step, which is then solved again (an active set);
* **friction cones** for the contacts with a pad direction: a residual ``w * min(0, g - margin)``
  with ``g = d . n_in - cos(atan(mu))``, zero inside the cone;
* each row leaving the batch when it converges (position residual within ``tolerance``, cones
  held) or stalls, so the batch shrinks as it goes.

A converged row is polished: its contact points are within ``tolerance`` (default 1e-10 m) of the
targets by the forward kinematics evaluated at the returned vector, inside the limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.robots.urdf.kinematics import KinematicModel


@dataclass(frozen=True)
class CompletionSettings:
    """Settings of :func:`complete`.

    Attributes:
        iterations: most Levenberg-Marquardt iterations per row.
        tolerance: largest contact-point error (m) of a converged row.
        damping: the constant part of the damping (m^2).
        friction_weight: weight (m) of the friction-cone residual against the position residual.
        friction_margin: how far inside a cone (in cosine) the friction residual aims.
        stall_iterations: a row that improved its error by less than ``stall_ratio`` over this many
            iterations, or whose damping grew a millionfold, is given up.
        stall_ratio: see ``stall_iterations``.
        damping_factors: the damping scales tried in parallel at each iteration (each row keeps the
            best trial step; the next iteration starts from the scale that won).
    """

    iterations: int = 40
    tolerance: float = 1e-10
    damping: float = 1e-9
    friction_weight: float = 0.1
    friction_margin: float = 1e-7
    stall_iterations: int = 6
    stall_ratio: float = 0.5
    damping_factors: tuple[float, ...] = (1.0,)


@dataclass(frozen=True)
class CompletionTargets:
    """What a batch of rows must reach.

    Attributes:
        points: (B, n, 3) target of each contact point.
        inward: (B, n, 3) inward contact normals (used for the contacts with a pad direction).
        cos_mu: cosine of the friction cone half-angle.
    """

    points: np.ndarray
    inward: np.ndarray
    cos_mu: float

    def rows(self, index: np.ndarray) -> CompletionTargets:
        """The targets of some rows."""
        return CompletionTargets(self.points[index], self.inward[index], self.cos_mu)

    @staticmethod
    def repeat(points: np.ndarray, inward: np.ndarray, cos_mu: float, count: int) -> CompletionTargets:
        """The same (n, 3) targets for ``count`` rows."""
        return CompletionTargets(np.broadcast_to(points, (count,) + points.shape),
                                 np.broadcast_to(inward, (count,) + inward.shape), cos_mu)


def friction_cosine(friction: float) -> float:
    """``cos(atan(mu))``: the smallest cosine between a pressing direction and the inward normal."""
    return 1.0 / math.sqrt(1.0 + friction * friction)


class _Residual:
    """Residual and Jacobian of rows: positions (x of every contact, y ..., z ...), then friction terms."""

    def __init__(self, model: KinematicModel, free: np.ndarray, settings: CompletionSettings):
        self.model = model
        self.free = free
        self.settings = settings
        self.padded = np.nonzero(model.padded)[0]
        self.nfree = int(np.sum(free))

    def __call__(self, q: np.ndarray, targets: CompletionTargets):
        ev = self.model.evaluate(q, jacobian=True, free=self.free)
        b = q.shape[0]
        diff = ev.points - targets.points
        r_pos = diff.transpose(0, 2, 1).reshape(b, -1)
        jac = ev.jacobian_cm.reshape(b, -1, self.nfree)
        pos_err = np.max(np.abs(r_pos), axis=1)
        if not len(self.padded):
            return r_pos, jac, pos_err, np.ones(b, dtype=bool)
        s = self.settings
        inward = targets.inward[:, self.padded]
        g = np.sum(ev.directions[:, self.padded] * inward, axis=-1) - targets.cos_mu
        short = g < s.friction_margin
        r_fric = s.friction_weight * np.minimum(g - s.friction_margin, 0.0)
        if np.any(short):
            dg = ev.alignment_gradient(targets.inward)[:, self.padded]  # (B, k, f)
            j_fric = (s.friction_weight * dg) * short[..., None]
        else:
            j_fric = np.zeros((b, len(self.padded), self.nfree))
        return (np.concatenate([r_pos, r_fric], axis=1), np.concatenate([jac, j_fric], axis=1), pos_err,
                np.all(g >= 0.0, axis=1))


def _step(jac: np.ndarray, r: np.ndarray, lam: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """Damped least-squares steps ``J^T (J J^T + lam I)^-1 (-r)`` of (B, rows, f) Jacobians (``eye``: arange(rows))."""
    a = jac @ np.swapaxes(jac, 1, 2)
    a[:, eye, eye] += lam[:, None]
    y = np.linalg.solve(a, -r[..., None])
    return (np.swapaxes(jac, 1, 2) @ y)[..., 0]


def _compiled(model: KinematicModel):
    """The model's compiled completion, or None (numba absent or switched off).

    Imported on first use (``UrdfRobot.warm_up`` makes that the partial IK's creation), not at the package's import.
    """
    from grasp_ik_ros.robots.urdf.compiled import kernel_for

    return kernel_for(model)


def complete(model: KinematicModel, start: np.ndarray, free: np.ndarray, targets: CompletionTargets,
             settings: CompletionSettings | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """Complete B starting configurations (see the module docstring).

    Args:
        model: the kinematics.
        start: (B, m) starting joint vectors; the joints outside ``free`` keep their values.
        free: (m,) bool, the joints the solver may move.
        targets: the targets of the B rows.
        settings: solver settings (defaults when None).

    Returns:
        (q (B, m), converged (B,) bool, evaluations): the final vectors (clipped into the limits),
        which rows converged, and how many configurations were evaluated in all.
    """
    s = settings or CompletionSettings()
    lower, upper = model.lower, model.upper
    q = np.clip(np.array(start, dtype=float), lower, upper)
    b = q.shape[0]
    converged = np.zeros(b, dtype=bool)
    free = np.asarray(free, dtype=bool)
    if b == 0 or not np.any(free):
        if b:
            _, _, pos_err, cone_ok = _Residual(model, free, s)(q, targets)
            converged = (pos_err <= s.tolerance) & cone_ok
        return q, converged, b
    kernel = _compiled(model)
    if kernel is not None:
        return kernel(q, free, targets, s)
    residual = _Residual(model, free, s)
    lo, hi = lower[free], upper[free]
    active = np.arange(b)
    tg = targets
    r, jac, pos_err, cone_ok = residual(q, tg)
    evaluations = b
    err = np.sum(r * r, axis=1)
    scale = np.ones(b)
    best_ref = err.copy()
    since = np.zeros(b, dtype=int)
    eye = np.arange(r.shape[1])
    factors = np.asarray(s.damping_factors, dtype=float)
    tries = len(factors)
    tg_tries = targets.rows(np.tile(active, tries))
    for _ in range(s.iterations + 1):
        done = pos_err <= s.tolerance
        done &= cone_ok
        # give up on rows that stall: little progress over stall_iterations, or damping exploded
        leave = since >= s.stall_iterations
        leave |= scale > 1e6
        leave |= done
        if leave.any():
            converged[active[done]] = True
            keep = ~leave
            if not keep.any():
                break
            active, r, jac, pos_err, cone_ok = active[keep], r[keep], jac[keep], pos_err[keep], cone_ok[keep]
            err, scale, best_ref, since = err[keep], scale[keep], best_ref[keep], since[keep]
            tg_tries = targets.rows(np.tile(active, tries) if tries > 1 else active)
        rows = len(active)
        qa = q[active]
        if tries == 1:
            qf, jac_t, r_t, lam = qa[:, free], jac, r, scale * (err + s.damping)
        else:
            qf = np.tile(qa[:, free], (tries, 1))
            jac_t = np.tile(jac, (tries, 1, 1))
            r_t = np.tile(r, (tries, 1))
            lam = (np.outer(factors, scale * (err + s.damping))).reshape(-1)
        step = _step(jac_t, r_t, lam, eye)
        # joints on a limit that the step pushes beyond it leave the step, which is solved again
        blocked = ((qf <= lo + 1e-12) & (step < 0)) | ((qf >= hi - 1e-12) & (step > 0))
        again = blocked.any(axis=1)
        if again.any():
            step[again] = _step(jac_t[again] * ~blocked[again][:, None, :], r_t[again], lam[again], eye)
        trial = qa if tries == 1 else np.tile(qa, (tries, 1))
        trial[:, free] = np.clip(qf + step, lo, hi)
        r_new, jac_new, pos_new, cone_new = residual(trial, tg_tries)
        evaluations += len(trial)
        if tries == 1:
            best_err = np.einsum('br,br->b', r_new, r_new)
            pick = None
        else:
            err_new = np.einsum('br,br->b', r_new, r_new).reshape(tries, rows)
            pick = np.argmin(err_new, axis=0)
            best_err = err_new[pick, np.arange(rows)]
        better = best_err < err
        if pick is None and better.all():
            q[active] = trial
            r, jac, pos_err, cone_ok, err = r_new, jac_new, pos_new, cone_new, best_err
            scale = np.maximum(scale * 0.1, 1.0)
        else:
            take = better.nonzero()[0] if pick is None else (pick * rows + np.arange(rows))[better]
            q[active[better]] = trial[take]
            r[better], jac[better], pos_err[better], cone_ok[better] = (r_new[take], jac_new[take], pos_new[take],
                                                                        cone_new[take])
            err = np.where(better, best_err, err)
            up = factors[pick] if pick is not None else 1.0
            scale = np.where(better, np.maximum(scale * up * 0.1, 1.0), scale * factors[-1] * 10.0)
        progress = err < s.stall_ratio * best_ref
        best_ref = np.where(progress, err, best_ref)
        since = np.where(progress, 0, since + 1)
    return q, converged, evaluations
