"""Batched forward kinematics and Jacobians of contact points, for any URDF tree.

A :class:`KinematicModel` is built once from a :class:`~grasp_ik_ros.robots.urdf.description.UrdfDescription`,
a base frame and the contact points (a point in each tip link's frame, optionally with a pad
normal). It keeps only what moves the contacts: the revolute, continuous and prismatic joints on
the paths from the base frame to the tip links (fixed joints folded into constant transforms).

* **Actuated joints** (the order of every joint vector ``q``): the independent moving joints on
  those paths plus the leaders of their mimic joints, in URDF document order. A mimic joint moves as
  ``multiplier * leader + offset``, chains of mimics resolved. Its limits, when it has any, narrow
  its leader's (the actuated limits are the intersection).
* **Speed**: every function is batched over configurations ``(B, m)``; joints at the same depth of
  the tree (the fingers of a hand) are computed together, so a 22-joint arm-and-hand takes 10 numpy
  steps, not 22. Rotations use ``R_origin @ rot(axis, q) = A + sin(q) A K + (1 - cos(q)) A K^2``
  with the three constant matrices precomputed: the local poses of all joints are one batched
  product of ``[1, sin q, 1 - cos q, q]`` with the constant terms.

Jacobians are analytic: a revolute joint with world axis z through o moves contact c at
``z x (c - o)`` and turns a pad direction d at ``z x d``; a prismatic joint moves c at ``z``.

**Memory** is linear in the joints: a column per (contact, moving ancestor) pair, summed into its
(contact, actuated joint) slot by index (:class:`PairScatter`), never a dense matrix of the joints
squared; forward kinematics of many configurations runs in chunks of at most :data:`POSE_CHUNK_BYTES`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.robots.urdf.description import UrdfDescription, UrdfJoint, UrdfJointType


@dataclass(frozen=True)
class ContactPoint:
    """A point that touches the object.

    Attributes:
        tip_link: the link that carries it.
        offset: (3,) the point in ``tip_link``'s frame (m).
        pad_normal: (3,) unit direction the finger presses in, ``tip_link`` frame; or None.
    """

    tip_link: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pad_normal: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class ActuatedJoint:
    """An actuated joint of the model.

    Attributes:
        name: URDF name.
        type: revolute, continuous or prismatic.
        lower: lower limit (narrowed by its mimic joints' limits).
        upper: upper limit.
    """

    name: str
    type: UrdfJointType
    lower: float
    upper: float


#: Bytes of joint poses (configurations x moving joints x 4 x 4) that :meth:`KinematicModel.evaluate`
#: computes at once without a Jacobian: the pruning's 4 098 samples of a 1 000-joint chain would hold 0.5 GB.
POSE_CHUNK_BYTES = 32 * 2**20


class PairScatter:
    """Sums pair columns into (contact, joint) slots: ``out[..., slot[p]] += gain[p] * col[..., p]``.

    The pairs are (contact, moving ancestor); each belongs to one slot (its contact, the actuated
    joint its moving joint follows), several only through mimic joints. The pairs are split into
    layers without a repeated slot, so each layer is one indexed assignment (one layer when the
    robot has no mimic joint on a contact path): memory and work linear in the pairs.

    Args:
        slots: (P,) the slot of each pair (-1: left out, a joint not differentiated by).
        gains: (P,) each pair's gain (its mimic multiplier; 1 for an independent joint).
        width: number of slots.
    """

    def __init__(self, slots: np.ndarray, gains: np.ndarray, width: int):
        self.width = int(width)
        self.layers: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        slots = np.asarray(slots, dtype=np.int64)
        gains = np.asarray(gains, dtype=float)
        kept = np.nonzero(slots >= 0)[0]
        seen: dict[int, int] = {}
        layer_of = np.empty(len(kept), dtype=np.int64)
        for i, slot in enumerate(slots[kept].tolist()):
            layer_of[i] = seen.get(slot, 0)
            seen[slot] = layer_of[i] + 1
        for layer in range(int(layer_of.max()) + 1 if len(kept) else 0):
            pairs = kept[layer_of == layer]
            gain = gains[pairs]
            self.layers.append((pairs, slots[pairs], None if np.all(gain == 1.0) else gain))

    def __call__(self, col: np.ndarray) -> np.ndarray:
        """``(..., width)`` from ``col (..., P)``."""
        out = np.zeros(col.shape[:-1] + (self.width,))
        for i, (pairs, slots, gains) in enumerate(self.layers):
            part = col[..., pairs] if gains is None else col[..., pairs] * gains
            if i == 0:
                out[..., slots] = part
            else:
                out[..., slots] += part
        return out


class ContactKinematics:
    """Contact points, pad directions and their Jacobians for B configurations.

    The Jacobians are kept component-major, ``(B, 3, n, f)``: reshaped to ``(B, 3 n, f)`` they are
    the Jacobian of the residual rows ordered (x of every contact, y of every contact, z ...), with
    no copy. ``f`` is the number of joints asked for (all m, or the free ones).

    Attributes:
        points: (B, n, 3) contact points, base frame.
        directions: (B, n, 3) pad directions (zero rows for contacts without a pad normal).
        jacobian_cm: (B, 3, n, f) d points / d q, component-major; None when not asked for.
    """

    def __init__(self, points: np.ndarray, directions: np.ndarray, jacobian_cm: np.ndarray | None = None,
                 axes: np.ndarray | None = None, model: KinematicModel | None = None,
                 scatter: PairScatter | None = None):
        self.points = points
        self.directions = directions
        self.jacobian_cm = jacobian_cm
        self._axes, self._model, self._scatter = axes, model, scatter
        self._djac: np.ndarray | None = None

    @property
    def jacobian(self) -> np.ndarray | None:
        """(B, n, 3, f) d points / d q (a view of :attr:`jacobian_cm`)."""
        return None if self.jacobian_cm is None else self.jacobian_cm.transpose(0, 2, 1, 3)

    def direction_jacobian_cm(self) -> np.ndarray:
        """(B, 3, n, f) d directions / d q, component-major (computed on first use)."""
        if self._djac is None:
            m = self._model
            col = _cross(self._axes, self.directions[:, m._pair_tip]) * m._pair_revolute
            b, n = self.points.shape[:2]
            self._djac = self._scatter(np.swapaxes(col, 1, 2)).reshape(b, 3, n, -1)
        return self._djac

    def alignment_gradient(self, inward: np.ndarray) -> np.ndarray:
        """(B, n, f) d (directions . inward) / d q for fixed (B, n, 3) vectors ``inward``.

        A revolute joint with world axis z turns a direction d at ``z x d``, so the derivative is
        ``(z x d) . w = z . (d x w)``: one product per (contact, moving joint) pair, summed into the
        joints by the scatter matrix, without the full direction Jacobian.
        """
        m = self._model
        pair_d = self.directions[:, m._pair_tip]
        col = np.sum(self._axes * _cross(pair_d, inward[:, m._pair_tip]), axis=-1) * m._pair_revolute[..., 0]
        b, n = self.points.shape[:2]
        return self._scatter(col).reshape(b, n, -1)

    @property
    def direction_jacobian(self) -> np.ndarray:
        """(B, n, 3, f) d directions / d q."""
        return self.direction_jacobian_cm().transpose(0, 2, 1, 3)


_EYE4 = np.eye(4)


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (..., 3) arrays (cheaper than ``np.cross`` for small arrays)."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    np.subtract(ay * bz, az * by, out=out[..., 0])
    np.subtract(az * bx, ax * bz, out=out[..., 1])
    np.subtract(ax * by, ay * bx, out=out[..., 2])
    return out


def _resolve_mimic(joint: UrdfJoint, by_name: dict[str, UrdfJoint]) -> tuple[UrdfJoint, float, float]:
    """The independent joint a (possibly chained) mimic follows, with the composed gain and offset."""
    gain, offset = 1.0, 0.0
    cur = joint
    while cur.mimic is not None:
        gain, offset = gain * cur.mimic.multiplier, offset * cur.mimic.multiplier + cur.mimic.offset
        cur = by_name[cur.mimic.joint]
    return cur, gain, offset


class KinematicModel:
    """Forward kinematics of contact points from a URDF (see the module docstring); immutable once built.

    Args:
        description: the parsed URDF.
        base_frame: the link whose frame the contacts are in.
        contacts: one :class:`ContactPoint` per finger.

    Raises:
        RobotDescriptionError: for a tip link that is missing or not below the base frame, or a
            floating or planar joint between them, or mimic limits that leave a joint no range.

    Attributes:
        joints: the actuated joints (the order of ``q``), limits narrowed by their mimics'.
        frame_names: the F moving joints on the contact paths (mimic joints included), parents first.
        frame_parent: (F,) index of each moving joint's nearest moving ancestor (-1: the base).
        frame_leader: (F,) the actuated joint each moving joint follows; ``frame_gain`` and
            ``frame_offset`` (F,) give its value ``gain * q[leader] + offset`` (its derivative: the gain).
        frame_revolute: (F,) True for revolute and continuous moving joints.
        frame_translations: (F, 3) each moving joint's origin in its moving parent's frame.
        ancestors: (n, F) True where a moving joint moves a contact.
        tip_offsets: (n, 3) each contact point in the frame of its last moving joint.
        padded: (n,) True for the contacts with a pad normal.
    """

    def __init__(self, description: UrdfDescription, base_frame: str, contacts: list[ContactPoint] | tuple):
        self.description = description
        self.base_frame = base_frame
        self.contacts = tuple(contacts)
        by_name = description.joint_by_name
        paths = [description.path(base_frame, c.tip_link) for c in self.contacts]
        for c, path in zip(self.contacts, paths):
            for joint in path:
                if joint.type in (UrdfJointType.FLOATING, UrdfJointType.PLANAR):
                    raise RobotDescriptionError(
                        f'{description.source}: <joint name="{joint.name}"> is {joint.type.value} and lies between '
                        f'the base frame {base_frame!r} and tip link {c.tip_link!r}; only revolute, continuous, '
                        'prismatic and fixed joints are supported there (choose a base frame below it)')
        # the moving joints on the paths ("frames"), parents before children
        frame_of: dict[str, int] = {}
        frames: list[UrdfJoint] = []
        parent: list[int] = []
        fixed: list[np.ndarray] = []
        tip_parent: list[int] = []
        tip_fixed: list[np.ndarray] = []
        for path in paths:
            above, acc = -1, np.eye(4)
            for joint in path:
                acc = acc @ joint.origin
                if not joint.type.moving:
                    continue
                if joint.name not in frame_of:
                    frame_of[joint.name] = len(frames)
                    frames.append(joint)
                    parent.append(above)
                    fixed.append(acc)
                above, acc = frame_of[joint.name], np.eye(4)
            tip_parent.append(above)
            tip_fixed.append(acc)
        # breadth-first order: the joints at one depth are a contiguous slice (one numpy step)
        depth: list[int] = []
        for i in range(len(frames)):
            depth.append(0 if parent[i] < 0 else depth[parent[i]] + 1)
        order = sorted(range(len(frames)), key=lambda i: (depth[i], i))
        new_index = {old: new for new, old in enumerate(order)}
        frames = [frames[i] for i in order]
        fixed = [fixed[i] for i in order]
        parent = [-1 if parent[i] < 0 else new_index[parent[i]] for i in order]
        depth = [depth[i] for i in order]
        tip_parent = [-1 if t < 0 else new_index[t] for t in tip_parent]
        # actuated joints: independent moving joints and the leaders of mimics, in document order
        sources = [_resolve_mimic(j, by_name) for j in frames]
        wanted = {leader.name for leader, _g, _o in sources}
        actuated = [j for j in description.joints if j.name in wanted]
        index = {j.name: i for i, j in enumerate(actuated)}
        lower = {j.name: j.lower for j in actuated}
        upper = {j.name: j.upper for j in actuated}
        for joint, (leader, gain, offset) in zip(frames, sources):
            if joint is leader or joint.type is UrdfJointType.CONTINUOUS or gain == 0.0:
                continue
            lo, hi = sorted(((joint.lower - offset) / gain, (joint.upper - offset) / gain))
            lower[leader.name] = max(lower[leader.name], lo)
            upper[leader.name] = min(upper[leader.name], hi)
            if lower[leader.name] > upper[leader.name]:
                raise RobotDescriptionError(
                    f'{description.source}: <joint name="{joint.name}"> mimics {leader.name!r}; its limits '
                    f'[{joint.lower:g}, {joint.upper:g}] leave {leader.name!r} no valid value')
        self.joints = tuple(ActuatedJoint(j.name, j.type, lower[j.name], upper[j.name]) for j in actuated)
        self.frame_names = tuple(j.name for j in frames)
        self.frame_parent = np.array(parent, dtype=int)
        self.tip_parent = np.array(tip_parent, dtype=int)
        nf, m, n = len(frames), len(actuated), len(self.contacts)
        # value of frame i = gain[i] * q[leader[i]] + offset[i]
        self.frame_leader = np.array([index[s[0].name] for s in sources], dtype=int)
        self.frame_gain = np.array([s[1] for s in sources], dtype=float)
        self.frame_offset = np.array([s[2] for s in sources], dtype=float)
        revolute = np.array([j.type is not UrdfJointType.PRISMATIC for j in frames], dtype=bool)
        self.frame_revolute = revolute
        a_rot = np.array([f[:3, :3] for f in fixed]).reshape(nf, 3, 3)
        axes = np.array([j.axis for j in frames]).reshape(nf, 3)
        skews = np.array([_skew(a) for a in axes]).reshape(nf, 3, 3)
        self._rot_a = a_rot
        self._rot_s = np.where(revolute[:, None, None], a_rot @ skews, 0.0)
        self._rot_c = np.where(revolute[:, None, None], a_rot @ skews @ skews, 0.0)
        self.frame_translations = np.array([f[:3, 3] for f in fixed]).reshape(nf, 3)
        self._slide = np.where(revolute[:, None], 0.0, np.einsum('fij,fj->fi', a_rot, axes))
        # local pose of each moving joint = [1, sin q, 1 - cos q, q] @ _local_terms (one batched matmul)
        terms = np.zeros((nf, 4, 4, 4))
        terms[:, 0, :3, :3] = a_rot
        terms[:, 0, :3, 3] = self.frame_translations
        terms[:, 0, 3, 3] = 1.0
        terms[:, 1, :3, :3] = self._rot_s
        terms[:, 2, :3, :3] = self._rot_c
        terms[:, 3, :3, 3] = self._slide
        self._local_terms = terms.reshape(nf, 4, 16)
        self._axis_joint = axes
        self._levels: list[tuple[slice, slice | np.ndarray]] = []
        starts = [i for i in range(nf) if i == 0 or depth[i] != depth[i - 1]] + [nf]  # depth-sorted: runs
        for first, end in zip(starts, starts[1:]):
            members = range(first, end)
            parents = sorted({nf if parent[i] < 0 else parent[i] for i in members})
            level = slice(members[0], members[-1] + 1)
            if len(parents) == 1:
                self._levels.append((level, slice(parents[0], parents[0] + 1)))
            else:
                self._levels.append((level, np.array([nf if parent[i] < 0 else parent[i] for i in members])))
        self._tip_slot = np.where(self.tip_parent < 0, nf, self.tip_parent)
        tf = np.array(tip_fixed).reshape(n, 4, 4)
        offsets = np.array([c.offset for c in self.contacts], dtype=float).reshape(n, 3)
        self.tip_offsets = np.einsum('nij,nj->ni', tf[:, :3, :3], offsets) + tf[:, :3, 3]
        normals = np.array([c.pad_normal if c.pad_normal is not None else (0.0, 0.0, 0.0) for c in self.contacts],
                           dtype=float).reshape(n, 3)
        self.padded = np.array([c.pad_normal is not None for c in self.contacts], dtype=bool)
        self._tip_normal = np.einsum('nij,nj->ni', tf[:, :3, :3], normals)
        self._tip_homogeneous = np.zeros((n, 4, 2))
        self._tip_homogeneous[:, :3, 0] = self.tip_offsets
        self._tip_homogeneous[:, 3, 0] = 1.0
        self._tip_homogeneous[:, :3, 1] = self._tip_normal
        ancestors = np.zeros((n, nf), dtype=bool)
        for k in range(n):
            f = tip_parent[k]
            while f >= 0:
                ancestors[k, f] = True
                f = parent[f]
        self.ancestors = ancestors
        # Jacobian columns are computed for (contact, moving ancestor) pairs only, then summed into
        # (contact, actuated joint) slots by index: J (B, 3, n m) from columns (B, 3, P)
        pair_tip, pair_frame = np.nonzero(ancestors)
        self._pair_tip, self._pair_frame = pair_tip, pair_frame
        self._pair_revolute = revolute[pair_frame][None, :, None].astype(float)
        self._pair_prismatic = 1.0 - self._pair_revolute
        self._pair_leader = self.frame_leader[pair_frame]
        self._scatter = PairScatter(pair_tip * m + self._pair_leader, self.frame_gain[pair_frame], n * m)
        self._scatters: dict[bytes, PairScatter] = {}

    # ------------------------------------------------------------------ accessors
    @property
    def joint_names(self) -> tuple[str, ...]:
        """Actuated joints, the order of ``q``."""
        return tuple(j.name for j in self.joints)

    @property
    def lower(self) -> np.ndarray:
        """(m,) lower limits."""
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        """(m,) upper limits."""
        return np.array([j.upper for j in self.joints])

    @property
    def n_contacts(self) -> int:
        """Number of contact points."""
        return len(self.contacts)

    def frame_values(self, q: np.ndarray) -> np.ndarray:
        """(B, F) values of the moving joints (mimic joints included) from (B, m) actuated values."""
        return q[:, self.frame_leader] * self.frame_gain + self.frame_offset

    # ------------------------------------------------------------------ kinematics
    def poses(self, q) -> np.ndarray:
        """Homogeneous poses of the moving joints' frames after their motion.

        Args:
            q: (B, m) joint vectors.

        Returns:
            (B, F + 1, 4, 4); slot F is the base frame (identity).
        """
        q = np.asarray(q, dtype=float)
        b = q.shape[0]
        nf = len(self.frame_names)
        theta = self.frame_values(q)
        coef = np.empty((b, nf, 1, 4))
        coef[..., 0, 0] = 1.0
        coef[..., 0, 1] = np.sin(theta)
        coef[..., 0, 2] = 1.0 - np.cos(theta)
        coef[..., 0, 3] = theta
        local = (coef @ self._local_terms).reshape(b, nf, 4, 4)
        out = np.empty((b, nf + 1, 4, 4))
        out[:, nf] = _EYE4
        for level, par in self._levels:
            out[:, level] = out[:, par] @ local[:, level]
        return out

    def frames(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Rotations and positions of the moving joints' frames: views of :meth:`poses`.

        Returns:
            (R (B, F + 1, 3, 3), p (B, F + 1, 3)); slot F is the base frame (identity).
        """
        poses = self.poses(q)
        return poses[..., :3, :3], poses[..., :3, 3]

    def axes(self, rot: np.ndarray) -> np.ndarray:
        """(B, F, 3) world axes of the moving joints, from the rotations of :meth:`frames`."""
        return (rot[:, :len(self.frame_names)] @ self._axis_joint[:, :, None])[..., 0]

    def _free_scatter(self, free: np.ndarray | None) -> PairScatter:
        """The pairs' scatter into (contact, free joint) slots (cached per mask)."""
        if free is None:
            return self._scatter
        free = np.asarray(free, dtype=bool)
        key = free.tobytes()
        hit = self._scatters.get(key)
        if hit is None:
            column = np.cumsum(free) - 1  # each free joint's column
            f = int(free.sum())
            slots = np.where(free[self._pair_leader], self._pair_tip * f + column[self._pair_leader], -1)
            hit = self._scatters[key] = PairScatter(slots, self.frame_gain[self._pair_frame], len(self.contacts) * f)
        return hit

    def evaluate(self, q, jacobian: bool = True, free: np.ndarray | None = None,
                 compiled: bool = False) -> ContactKinematics:
        """Contact points, pad directions and (optionally) their Jacobians.

        Args:
            q: (B, m) joint vectors.
            jacobian: compute the Jacobian of the points (the directions' on demand).
            free: (m,) bool, the joints to differentiate by (default all).
            compiled: compute them with the model's compiled kernel
                (:func:`~grasp_ik_ros.robots.urdf.compiled.kernel_for`, made on first use; numpy where it is
                not enabled): the same quantities to rounding (1 ulp on the Panda and the UR5 + Allegro), 4-9x
                faster per call. A caller asks for it always or never, so its results do not depend on what
                ran before in the process.
        """
        if compiled:
            from grasp_ik_ros.robots.urdf.compiled import kernel_for

            kernel = kernel_for(self)
            if kernel is not None:
                points, dirs, jac, z = kernel.contact_kinematics(np.asarray(q, dtype=float), jacobian, free)
                if not jacobian:
                    return ContactKinematics(points, dirs)
                return ContactKinematics(points, dirs, jac, z, self, self._free_scatter(free))
        if not jacobian:
            q = np.asarray(q, dtype=float)
            rows = max(1, POSE_CHUNK_BYTES // (128 * (len(self.frame_names) + 1)))
            if q.shape[0] > rows:  # many configurations of a large robot: bounded memory
                parts = [self.evaluate(q[i:i + rows], jacobian=False) for i in range(0, q.shape[0], rows)]
                return ContactKinematics(np.concatenate([p.points for p in parts]),
                                         np.concatenate([p.directions for p in parts]))
        poses = self.poses(q)
        rot, pos = poses[..., :3, :3], poses[..., :3, 3]
        tips = poses[:, self._tip_slot] @ self._tip_homogeneous  # (B, n, 4, 2): the point, the pad direction
        points, dirs = tips[..., :3, 0], tips[..., :3, 1]
        if not jacobian:
            return ContactKinematics(points, dirs)
        b, n = points.shape[:2]
        frames = self._pair_frame
        z = self.axes(rot)[:, frames]  # (B, P, 3)
        lever = points[:, self._pair_tip] - pos[:, frames]
        col = _cross(z, lever) * self._pair_revolute + z * self._pair_prismatic
        scatter = self._free_scatter(free)
        jac = scatter(np.swapaxes(col, 1, 2)).reshape(b, 3, n, -1)
        return ContactKinematics(points, dirs, jac, z, self, scatter)

    def points(self, q) -> np.ndarray:
        """(B, n, 3) contact points of (B, m) joint vectors."""
        return self.evaluate(q, jacobian=False).points
