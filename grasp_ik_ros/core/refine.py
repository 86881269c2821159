"""Continuous refinement of the search's leaves: the grid value of a range replaced by the cost's optimum.

The tree discretizes each range at resolution R, so the leaf the search picks sits on a grid value;
when the contacts move a little, the best grid value can jump to its neighbour (a joint moving by a
grid step, 0.1-0.2 rad on a planar arm). :func:`refine_leaves` moves each leaf along the set of
configurations that keep every fingertip on its contact, down the joint term of the cost
``sum_j w_j |q_j - e_j|`` towards its reference e. The optimum of that term on the contact
manifold moves continuously with the contacts, so the answer does too; and leaves that differ only
by their grid value end at the same optimum.

Each step is an iteratively reweighted least-squares (IRLS) step of the L1 term with the contact
constraints linearized (a weighted minimum-norm step, one small linear solve per leaf), the joints
on a limit held there where the pull or the step would push them past it (a clipped step leaves the contacts);
the steps of every leaf are made together (one batched Jacobian per step).
Given the contacts' cones (``cones``: inward normals and ``cos(atan(mu))``), a step also keeps each pad in its
friction cone: a pad whose linearized step would leave the cone (``d . n_in < cos_mu + CONE_MARGIN``) holds it at
the margin (a constraint row of the same linear solve, an active set made in up to CONE_ROUNDS passes). Without it the
joint term pulls the pads towards the references' own orientations, out of the cones of an object shaped otherwise
(UR5 + Allegro, bench.collisions seed 1, sets 24 and 30: every refined leaf 1-5 degrees outside a cone, and the
completions they came from, inside, crowded out of the kept candidates by them).
The refined leaves are only proposals: the search scores them as it scores any leaf, and the solver
verifies every answer by forward kinematics (limits, friction cones, contacts) before returning it.
A leaf stops once no joint moves, or (``settle``) once the rest of its steps, a geometric series at the rate of
its last steps, would move its joints less than a 25th of what ``bench.stability`` calls the same answer: the
slow tail of the IRLS steps (rates 0.9-0.96 a step on the Panda) is not walked to 1e-9.
Plain numpy; the robot is seen only through ``fingertip_jacobian``, ``pressing_jacobian`` (with cones) and its
limits (its joints' kinds for the settle tolerances).
"""

from __future__ import annotations

import numpy as np

from grasp_ik_ros.core.robot import JointKind

__all__ = ['REFINE_ITERATIONS', 'SETTLE_M', 'SETTLE_RAD', 'friction_cones', 'onto_contacts', 'refine_leaves',
           'settle_tolerances']

#: Most IRLS steps a refinement makes (it stops earlier when no joint moves more than 1e-9, or once settled).
REFINE_ITERATIONS = 40
#: A refinement whose remaining steps would move no joint further than this (rad, m) has settled: a 25th of what
#: ``bench.stability`` calls the same answer (0.05 rad / 5 mm), so a set and its copy, each stopped on its own side
#: of its optimum, differ by at most a twelfth of it by where they stopped (a tenth, 0.005 rad, lost a Panda pair).
SETTLE_RAD, SETTLE_M = 0.002, 0.0002
#: The largest move of a joint in one step (rad or m): the linearization's trust region.
MAX_STEP = 0.15
#: The Gauss-Newton steps onto the contacts stop when every fingertip is this close to its contact (m).
ONTO_ERROR = 1e-10
#: Most Gauss-Newton steps of the last projection onto the contacts (they stop once every leaf is within the error):
#: a coherent solve's warm start on the UR5 + Allegro needed 10-20 from the last answer's joints (6 left 1e-5 m).
ONTO_ITERATIONS = 20
#: IRLS floor of |q_j - e_j|, as a fraction of the joint's span (a joint at its reference stays there).
FLOOR = 1e-5
#: How far inside its friction cone (in cosine) a pad held by the cone constraint is kept (about 0.01 degree at 26.6).
CONE_MARGIN = 1e-4
#: Passes of the cone constraints' active set per step (each adds the pads its last step would take out).
CONE_ROUNDS = 3
#: Most minimum-norm steps onto the contacts and into the cones after the last IRLS step (whose linearization a long
#: step leaves: up to 0.002 in cosine on random UR5 + Allegro leaves refined towards far references).
CONE_PROJECTIONS = 4
#: ``np.max`` and ``np.sum``'s reductions without their wrappers (the same ufunc reductions).
_MAX, _SUM = np.maximum.reduce, np.add.reduce


def refine_leaves(robot, qs: np.ndarray, targets: np.ndarray, points: np.ndarray, weights: np.ndarray,
                  iterations: int = REFINE_ITERATIONS, with_error: bool = False, error: float = ONTO_ERROR,
                  settle: np.ndarray | None = None, cones: tuple[np.ndarray, float] | None = None):
    """Leaves moved along their contact manifolds down the weighted L1 distance to their references.

    Args:
        robot: the robot (``fingertip_jacobian``, ``lower``, ``upper``).
        qs: (K, m) the leaves (each puts its fingertips on its contacts).
        targets: (K, m) each leaf's reference joint vector.
        points: (K, n, d) each leaf's contacts in finger order (its assignment applied).
        weights: (m,) the joint term's weights ``w_j`` (>= 0).
        iterations: most steps (0: the leaves only put onto their contacts, as a coherent solve's warm start).
        with_error: also return each leaf's largest fingertip-to-contact distance.
        error: the last Gauss-Newton steps stop when every fingertip is this close to its contact (m).
        settle: (m,) or None: a leaf also stops once the rest of its steps, a geometric series at the rate of its
            last two, would move no joint j by more than ``settle[j]`` (None: only the 1e-9 rule).
        cones: ``(inward (K, n, d), cos_mu)``: each leaf's inward contact normals in finger order and the cosine of
            the friction cone's half-angle; the steps keep the pads (fingers with a pressing direction) in their
            cones (see the module docstring). None: the cones are not looked at.

    Returns:
        (K, m) the refined leaves (the fingertips put back on the contacts to about 1e-12 m; a leaf
        whose steps did not converge is returned as far as it went: the caller scores and checks it);
        with ``with_error``, ``(leaves, (K,) errors)``.
    """
    q = np.array(qs, dtype=float, copy=True)
    targets = np.asarray(targets, dtype=float)
    k, m = q.shape
    lower, upper = np.asarray(robot.lower, dtype=float), np.asarray(robot.upper, dtype=float)
    spans = np.maximum(upper - lower, 1e-12)
    w = np.asarray(weights, dtype=float)
    floor = FLOOR * spans
    eps = 1e-9 * max(float(w.max()), 1e-12) / spans  # joints of no weight move freely, but not without bound
    active = np.ones(k, dtype=bool)
    ridge = None
    low_end, high_end = lower + 1e-12, upper - 1e-12
    inv_settle = None if settle is None else 1.0 / np.broadcast_to(np.asarray(settle, dtype=float), (m,))
    last = np.zeros(k)  # each leaf's last step, in units of ``settle`` (no rate before two steps)
    rate = np.full(k, np.inf)
    for _ in range(iterations):
        if not active.any():
            break
        idx = np.flatnonzero(active)
        every = len(idx) == k  # no row left yet: the arrays themselves, not copies
        qa = q[idx]
        tips, jac = robot.fingertip_jacobian(qa)
        r = (tips - (points if every else points[idx])).reshape(len(idx), -1)
        d = qa - (targets if every else targets[idx])
        h = w / np.maximum(np.abs(d), floor) + eps  # (K, m) the IRLS weights of the L1 term
        hinv = 1.0 / h
        # joints on a limit whose unconstrained pull goes past it are held there
        low, high = qa <= low_end, qa >= high_end
        held = (low & (d > 0)) | (high & (d < 0))
        for again in (True, False):
            hinv_f = np.where(held, 0.0, hinv)
            dfree = np.where(held, 0.0, d)
            # x = -d + Hinv J^T mu with J x = -r: (J Hinv J^T) mu = J d - r
            jh = jac * hinv_f[:, None, :]
            a = jh @ np.swapaxes(jac, 1, 2)
            if ridge is None:
                ridge = 1e-12 * np.eye(a.shape[-1])
            a += ridge * np.maximum(a.trace(axis1=1, axis2=2), 1e-12)[:, None, None]
            rhs = np.einsum('kij,kj->ki', jac, dfree) - r
            mu = np.linalg.solve(a, rhs[..., None])[..., 0]
            x = np.einsum('kij,ki->kj', jh, mu) - dfree
            # a joint on a limit the step pushes past (to put the tips back on the contacts) is held too, once:
            # clipped, the step would leave the contacts
            past = ((low & (x < 0)) | (high & (x > 0))) & ~held
            if not again or not past.any():
                break
            held |= past
        if cones is not None:
            x = _in_cones(robot, qa, x, jac, r, dfree, hinv_f, cones[0] if every else cones[0][idx], cones[1])
        big = _MAX(np.abs(x), axis=1)
        x *= np.minimum(1.0, MAX_STEP / np.maximum(big, 1e-300))[:, None]
        qn = np.minimum(np.maximum(qa + x, lower), upper)  # np.clip's values, without its overhead
        q[idx] = qn
        x = np.abs(qn - qa)  # the move made: a step pushing a joint past its limit moves less (or not at all)
        done = _MAX(x, axis=1) < 1e-9
        if inv_settle is not None:
            size = _MAX(x * inv_settle, axis=1)
            ratio = size / np.maximum(last[idx], 1e-300)
            slow = np.maximum(ratio, rate[idx])  # the slower of the last two rates
            # size * slow / (1 - slow): the tail's length (slow capped at 1 where the test is False anyway: no 0 * inf)
            done |= (slow < 1.0) & (size * np.minimum(slow, 1.0) <= 1.0 - slow)
            last[idx], rate[idx] = size, ratio
        active[idx[done]] = False
    q, errors = onto_contacts(robot, q, points, lower, upper, ONTO_ITERATIONS, error=error)
    if cones is not None:  # (then polished: the contacts' last steps move a pad by far less than the margin)
        q = _onto_cones(robot, q, points, cones, lower, upper)
        q, errors = onto_contacts(robot, q, points, lower, upper, ONTO_ITERATIONS, error=error)
    return (q, errors) if with_error else q


def friction_cones(normals: np.ndarray, leaves, friction: float) -> tuple[np.ndarray, float]:
    """:func:`refine_leaves`'s ``cones`` of K leaves (or their assignments) on contacts of outward ``normals``."""
    assignments = [getattr(c, 'assignment', c) for c in leaves]
    return -np.asarray(normals)[np.array(assignments, dtype=int)], 1.0 / np.sqrt(1.0 + friction * friction)


def _in_cones(robot, qa, x, jac, r, dfree, hinv, inward, cos_mu):
    """The IRLS steps ``x`` with the pads that they would take out of their cones held at :data:`CONE_MARGIN`.

    The same weighted minimum-norm step with rows ``G x = cos_mu + CONE_MARGIN - g`` added for the active pads
    (``g = d . n_in``, ``G`` its gradient); the inactive rows are zero with a unit diagonal, so every leaf's system
    keeps its size (one batched solve a pass).
    """
    press, djac = robot.pressing_jacobian(qa)  # (K, n, d), (K, n, d, m)
    pads = _SUM(press * press, axis=-1) > 1e-24
    if not pads.any():
        return x
    g = _SUM(press * inward, axis=-1) - (cos_mu + CONE_MARGIN)  # (K, n): >= 0 inside by the margin
    grad = np.einsum('knim,kni->knm', djac, inward)
    active = np.zeros(g.shape, dtype=bool)
    n3 = jac.shape[1]
    for _ in range(CONE_ROUNDS):
        new = pads & ~active & (g + np.einsum('knm,km->kn', grad, x) < -1e-12)
        if not new.any():
            break
        active |= new
        rows = np.flatnonzero(active.any(axis=1))
        gr = grad[rows] * active[rows][..., None]
        big = np.concatenate([jac[rows], gr], axis=1)  # (R, 3n + n, m)
        bh = big * hinv[rows][:, None, :]
        a = bh @ np.swapaxes(big, 1, 2)
        a += 1e-12 * np.eye(a.shape[-1]) * np.maximum(a.trace(axis1=1, axis2=2), 1e-12)[:, None, None]
        cone = n3 + np.arange(active.shape[1])
        a[:, cone, cone] += ~active[rows]  # (the inactive cone rows: mu = 0)
        rhs = np.concatenate([np.einsum('kij,kj->ki', jac[rows], dfree[rows]) - r[rows],
                              np.where(active[rows], np.einsum('knm,km->kn', gr, dfree[rows]) - g[rows], 0.0)],
                             axis=1)
        mu = np.linalg.solve(a, rhs[..., None])[..., 0]
        x = x.copy()
        x[rows] = np.einsum('kij,ki->kj', bh, mu) - dfree[rows]
    return x


def _onto_cones(robot, q, points, cones, lower, upper):
    """Leaves with a pad outside its cone moved onto their contacts and to the cone's margin (minimum-norm steps)."""
    inward, cos_mu = cones
    for _ in range(CONE_PROJECTIONS):
        press = robot.fingertips(q).pressing
        pads = _SUM(press * press, axis=-1) > 1e-24
        rows = np.flatnonzero(np.any(pads & (_SUM(press * inward, axis=-1) < cos_mu + 0.5 * CONE_MARGIN), axis=1))
        if not len(rows):
            break
        tips, jac = robot.fingertip_jacobian(q[rows])
        r = (tips - points[rows]).reshape(len(rows), -1)
        a = jac @ np.swapaxes(jac, 1, 2)
        a += 1e-12 * np.eye(a.shape[-1]) * np.maximum(a.trace(axis1=1, axis2=2), 1e-12)[:, None, None]
        x = np.einsum('kij,ki->kj', jac, np.linalg.solve(a, -r[..., None])[..., 0])
        zero = np.zeros_like(x)
        x = _in_cones(robot, q[rows], x, jac, r, zero, np.ones_like(x), inward[rows], cos_mu)
        big = _MAX(np.abs(x), axis=1)
        x *= np.minimum(1.0, MAX_STEP / np.maximum(big, 1e-300))[:, None]
        q = q.copy()
        q[rows] = np.minimum(np.maximum(q[rows] + x, lower), upper)
    return q


def settle_tolerances(robot) -> np.ndarray:
    """(m,) :data:`SETTLE_M` for a prismatic joint, :data:`SETTLE_RAD` for the others (``refine_leaves``' settle)."""
    return np.array([SETTLE_M if j.kind is JointKind.PRISMATIC else SETTLE_RAD for j in robot.joints])


def onto_contacts(robot, q: np.ndarray, points: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                   iterations: int = 6, error: float = ONTO_ERROR,
                   scale: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton steps (minimum norm) putting the fingertips on their contacts; the leaves and their errors.

    ``scale`` (m,): the steps are of minimum norm in ``q / scale`` (a joint of a larger scale moves more; default 1).
    """
    s = np.ones(q.shape[-1]) if scale is None else np.asarray(scale, dtype=float)
    ridge = 1e-9 * np.eye(points.shape[-2] * points.shape[-1])  # (n d, n d): the rows of the contacts
    for step in range(iterations + 1):
        tips, jac = robot.fingertip_jacobian(q)
        gap = tips - points
        errors = _MAX(np.sqrt(_SUM(gap * gap, axis=-1)), axis=-1)  # np.linalg.norm's sum, without its wrapper
        if float(_MAX(errors)) <= error or step == iterations:
            break
        r = gap.reshape(len(q), -1)
        sk = s
        for again in (True, False):  # a joint on a limit the step pushes past is held there (clipped, it stays off)
            js = jac * sk[..., None, :]
            a = js @ np.swapaxes(js, 1, 2)
            a += ridge * np.maximum(a.trace(axis1=1, axis2=2), 1e-12)[:, None, None]
            x = -sk * np.einsum('kji,kj->ki', js, np.linalg.solve(a, r[..., None])[..., 0])  # S (JS)^T (JS (JS)^T)^-1 r
            past = ((q <= lower + 1e-12) & (x < 0)) | ((q >= upper - 1e-12) & (x > 0))
            if not again or not past.any():
                break
            sk = np.where(past, 0.0, np.broadcast_to(s, q.shape))
        big = _MAX(np.abs(x), axis=1)  # near a singular arm a full step would leave for another branch
        x *= np.minimum(1.0, MAX_STEP / np.maximum(big, 1e-300))[:, None]
        q = np.minimum(np.maximum(q + x, lower), upper)
    return q, errors
