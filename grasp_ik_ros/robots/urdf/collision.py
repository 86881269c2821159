"""Collision geometry of a URDF robot and the check of a grasp against the object, obstacles and itself.

The geometry is each link's ``<collision>`` elements: ``box``, ``cylinder`` and ``sphere`` as
python-fcl's primitives, ``mesh`` (STL, DAE, OBJ, ... read by trimesh, ``scale`` applied) as the
convex hull of its vertices (conservative: a hull contains its mesh). URIs are resolved by
:mod:`~grasp_ik_ros.robots.urdf.packages`. A mesh that cannot be found or read leaves its link
unchecked, said in :attr:`CollisionModel.notes` (and in every answer), so one bad file does not
stop the robot.

What a grasp ``q`` must keep clear (signed distances by python-fcl's GJK/EPA; negative inside):

* **the object** (``contacts.shape``): every link; the tip links (the fingers' pads, with the links
  fixed to them) may be up to :data:`PAD_TOLERANCE` inside it (they touch it at their contacts), and the geometry
  whose bounding sphere holds its contact point also what its tilt in the friction cone presses in: its bounding
  radius times the sine of the angle between the pad's direction and the inward normal (a flat pad
  tilted by 15 degrees on a face has its edge 0.26 half-widths inside it); that geometry's surface points
  farther than :data:`PAD_REACH` from the contact keep to PAD_TOLERANCE (the touch is at the contact, not
  along the finger: the Allegro's distal box is wider than its tip sphere, and tilted its far end went in),
  decided exactly by :func:`depth_beyond`;
* **obstacles** (``contacts.meta['obstacles']``: :class:`~grasp_ik_ros.core.shapes.Shape` s in the
  base frame, e.g. a table): every link;
* **itself**: every pair of links on different rigid bodies, except adjacent bodies (one moving
  joint apart, links without geometry skipped as MoveIt does) and the pairs an SRDF disables.

Only pairs that may come closer than needed are given to fcl (the broad phase): the geometries'
bounding spheres, and for those near, their bounding boxes (against a convex shape's face planes,
a box table or a primitive object; against each other by the separating axes), all lower bounds of
the signed distance; a check
without the clearance asked skips every pair whose bound is above its allowed depth. A shape's fcl
geometry is made once per content (the same table under every object is one). The link placements
are one batched product of the kinematics' frame poses.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.robots.urdf import mesh_hulls
from grasp_ik_ros.robots.urdf.description import UrdfDescription, transform
from grasp_ik_ros.robots.urdf.packages import resolve_uri
from grasp_ik_ros.robots.urdf.srdf import disabled_pairs

#: How far (m) a finger's tip link may be inside the object (it touches the object at its contact).
PAD_TOLERANCE = 1e-3
#: How far (m) anything else may be inside: the numerical noise of GJK/EPA.
TOLERANCE = 1e-6
#: A pad's surface points farther than this (m) from its contact are no part of its touch: they keep to PAD_TOLERANCE
#: (the definition of bench.collisions's independent check).
PAD_REACH = 0.02
#: :func:`depth_beyond` decides to this (m): a pad is refused when its points beyond the reach may be deeper than
#: PAD_TOLERANCE by its bound and its cells are this small (or too many): at most this much stricter than exact.
REACH_RESOLUTION = 5e-5
#: Most cells :func:`depth_beyond` refines at once (then it decides by its bound: conservative).
REACH_CELLS = 4096
#: :func:`depth_beyond` reports a refused pad's deepest point beyond the reach to this (m).
REACH_DEEPEST = 2.5e-4
#: :func:`depth_beyond` starts from squares of 1 / 2 ** this of a face's side (a sphere's: of a cube's).
REACH_START = 2
#: The object's name in the messages.
OBJECT = 'the object'


#: Added to the first collision of two links in a violation list.
SELF_PAIR_HINT = (" (if these links never touch on the real robot, disable the pair: an SRDF's <disable_collisions>, "
                  '--srdf or the semantic_description parameter)')


@dataclass(frozen=True)
class CollisionHit:
    """One checked pair: its signed distance (m, negative inside) and how much depth it is allowed."""

    distance: float
    allowed: float
    first: str
    second: str

    @property
    def pair(self) -> str:
        """``'a / b'``."""
        return f'{self.first} / {self.second}'

    #: True when ``second`` is the object or an obstacle (not a link)
    obstacle: bool = False
    #: where on the link, when not the whole of it (a pad's part away from its contact)
    where: str = ''

    @property
    def colliding(self) -> bool:
        """True when the pair is deeper inside each other than allowed."""
        return self.distance < -self.allowed

    def sentence(self) -> str:
        """What is wrong, for a violation list."""
        depth = -self.distance * 1e3
        if self.obstacle:
            allowed = f' (a pad may touch it {self.allowed * 1e3:.1f} mm deep)' if self.allowed >= PAD_TOLERANCE else ''
            return f'{self.first} is {depth:.1f} mm inside {self.second}{self.where}{allowed}'
        return f'{self.first} and {self.second} collide ({depth:.1f} mm deep)'


@dataclass
class CollisionReport:
    """The check of one grasp.

    Attributes:
        collisions: the pairs deeper inside each other than allowed.
        clearance: the smallest signed distance (m) of a pair other than a pad at the object, or None
            when there is no such pair within reach of the broad phase.
        pair: that pair (``'a / b'``).
        notes: what was not checked (links without geometry, meshes that could not be read).
    """

    collisions: list[CollisionHit]
    clearance: float | None
    pair: str
    notes: tuple[str, ...]

    def to_dict(self, links=()) -> dict:
        """The answer's ``stats['collision']`` (``links``: the robot's, to name those in collision)."""
        links = set(links) or {h.first for h in self.collisions}
        out = {'collisions': [h.sentence() for h in self.collisions],
               'links_in_collision': sorted({n for h in self.collisions for n in (h.first, h.second) if n in links}),
               'clearance_m': None if self.clearance is None else float(self.clearance), 'pair': self.pair}
        if self.notes:
            out['notes'] = list(self.notes)
        return out


def _fcl():
    return mesh_hulls.collision_library('fcl')  # python-fcl: imported when a robot with collision geometry is made


def _convex(vertices: np.ndarray, faces: np.ndarray):
    fcl = _fcl()
    flat = np.hstack([np.full((len(faces), 1), 3), faces]).ravel().astype(np.int64)
    return fcl.Convex(np.ascontiguousarray(vertices, dtype=float), len(faces), flat)


def _hull(vertices: np.ndarray, where: str):
    return mesh_hulls.hull(vertices, where)


@dataclass
class _Geometry:
    link: str
    fcl: object  # an fcl.CollisionObject
    local: np.ndarray  # (4, 4) in the link's rigid body frame (the kinematics' slot)
    center: np.ndarray  # (3,) bounding sphere centre, geometry frame
    radius: float
    drawing: tuple = ()  # ('box', size) / ('cylinder', (radius, length)) / ('sphere', radius) / ('mesh', (v, f))


def _box_of(drawing: tuple) -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), half extents (3,)) of a geometry's bounding box in its own frame (from its drawing)."""
    kind, value = drawing
    if kind == 'box':
        return np.zeros(3), 0.5 * np.asarray(value, dtype=float)
    if kind == 'cylinder':
        return np.zeros(3), np.array([value[0], value[0], 0.5 * value[1]])
    if kind == 'sphere':
        return np.zeros(3), np.full(3, float(value))
    lo, hi = value[0].min(axis=0), value[0].max(axis=0)
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


def _planes(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 4) unit outward normals and offsets of a closed mesh's faces (``n . x - d``: > 0 outside a face)."""
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1)[:, None]
    return np.column_stack([n, np.einsum('ij,ij->i', n, a)])


#: A mesh is taken as convex without a hull when no vertex is farther outside a face's plane than this
#: fraction of its size (the rounding of a primitive's vertices); otherwise, and above :data:`CONVEX_TEST_SIZE`
#: vertex-face products, its hull decides (convex when the hull's volume is the mesh's to 1e-6).
CONVEX_RTOL = 1e-9
CONVEX_TEST_SIZE = 2_000_000


def _is_convex(vertices: np.ndarray, faces: np.ndarray, planes: np.ndarray) -> bool | None:
    """True/False when every vertex is behind every face plane (a closed, outward mesh: convex); None: too big.

    ``vertices``: those the faces use.
    """
    if len(vertices) * len(faces) > CONVEX_TEST_SIZE:
        return None
    size = float(np.max(np.ptp(vertices, axis=0)))
    return bool(np.max(vertices @ planes[:, :3].T - planes[:, 3]) <= CONVEX_RTOL * size)


def _surface_cells(drawing: tuple, level: int = REACH_START):
    """A box's or a sphere's surface as squares for :func:`depth_beyond`: ``(cells, spread, radius)``, or None.

    ``cells`` (C, 3, 3): each square's centre, half side vectors ``u`` and ``v`` (a box's face split in
    ``2 ** level`` a side; its points ``centre + s u + t v``, ``s, t`` in [-1, 1]); a sphere's are a cube's faces
    pushed onto the sphere of ``radius`` from its centre (a cell's sides are great circles). ``spread`` (C,):
    how far a square's points may be from its centre's (a box: its half diagonal; a sphere: ``radius`` times the
    cube square's, the projection from outside the unit ball shrinking distances), halved with each split.
    """
    kind, value = drawing
    if kind == 'box':
        h, r = 0.5 * np.asarray(value, dtype=float), 0.0
    elif kind == 'sphere':
        h, r = np.ones(3), float(value)
    else:
        return None
    n = 2 ** level
    offsets = (2.0 * np.arange(n) + 1.0) / n - 1.0  # the squares' centres in [-1, 1]
    s, t = (a.ravel() for a in np.meshgrid(offsets, offsets, indexing='ij'))
    cells = []
    for axis in range(3):
        a, b = (k for k in range(3) if k != axis)
        for sign in (-1.0, 1.0):
            c = np.zeros((n * n, 3))
            c[:, axis], c[:, a], c[:, b] = sign * h[axis], s * h[a], t * h[b]
            u, v = np.zeros((n * n, 3)), np.zeros((n * n, 3))
            u[:, a], v[:, b] = h[a] / n, h[b] / n
            cells.append(np.stack([c, u, v], axis=1))
    cells = np.concatenate(cells)
    spread = np.linalg.norm(cells[:, 1] + cells[:, 2], axis=1) * (r if r else 1.0)
    return cells, spread, r


def _cap_depth(centre: np.ndarray, radius: float, contact: np.ndarray, reach: float, planes: np.ndarray) -> float:
    """A bound (m) of how deep a sphere's points farther than ``reach`` from ``contact`` are in a convex object.

    Those points are the cap ``u . w >= cos0`` (``w`` from the contact to the centre); over it each face plane's
    depth ``d - n . x`` is largest at ``-n`` when that is in the cap, else on its rim (``cos0 n.w - sin0 |n x w|``
    the least ``n . u``); the least over the faces bounds the depth of every cap point.
    """
    v = centre - contact
    length = float(np.linalg.norm(v))
    if length <= 0.0:
        return math.inf
    cos0 = (reach * reach - length * length - radius * radius) / (2.0 * radius * length)
    if cos0 > 1.0:
        return -math.inf  # no point of it is that far
    cos0 = max(cos0, -1.0)
    sin0 = math.sqrt(max(0.0, 1.0 - cos0 * cos0))
    nw = planes[:, :3] @ (v / length)
    least = np.where(-nw >= cos0, -1.0, cos0 * nw - sin0 * np.sqrt(np.maximum(0.0, 1.0 - nw * nw)))
    return float(np.min(planes[:, 3] - planes[:, :3] @ centre - radius * least))


#: The four quarters of a square: (s, t) of their centres, in half sides.
_QUARTERS = np.array([[-0.5, -0.5], [-0.5, 0.5], [0.5, -0.5], [0.5, 0.5]])


def depth_beyond(cells, pose: np.ndarray, contact: np.ndarray, reach: float, limit: float, depth) -> float:
    """How deep (m) a geometry's surface points farther than ``reach`` from ``contact`` are, decided against ``limit``.

    ``cells``: :func:`_surface_cells`; ``depth(points (n, 3))``: their signed depth in the object (m, > 0 inside,
    1-Lipschitz: a convex object's least face-plane distance, or the distance to its surface). A branch and
    bound over the surface's squares: each is bounded by its centre's depth plus its spread (no point of it is
    farther from the centre), and split in four while it may hold a point beyond the reach deeper than
    ``limit`` (once one is found: deeper than the deepest found by :data:`REACH_DEEPEST`). Returns that deepest
    point's depth when it is deeper than ``limit`` (a point of the surface: exact to REACH_DEEPEST), else a
    bound at most ``limit``, or, when the squares open are :data:`REACH_RESOLUTION` small or more than
    :data:`REACH_CELLS`, their bound (conservative: refused though at most that much from ``limit``).
    """
    cells, spread, radius = cells
    rot, shift = pose[:3, :3], pose[:3, 3]
    best = -np.inf
    while True:
        local = cells[:, 0]
        if radius:
            local = local * (radius / np.linalg.norm(local, axis=1))[:, None]
        centre = local @ rot.T + shift
        far = np.linalg.norm(centre - contact, axis=1)
        d = depth(centre)
        real = far > reach
        if np.any(real):
            best = max(best, float(np.max(d[real])))
        reaching = far + spread > reach
        open_ = reaching & (d + spread > (limit if best <= limit else best + REACH_DEEPEST))
        if not np.any(open_):
            return best if best > limit else float(np.max(np.where(reaching, d + spread, best)))
        if np.max(spread[open_]) <= REACH_RESOLUTION or np.count_nonzero(open_) * 4 > REACH_CELLS:
            return best if best > limit else float(np.max((d + spread)[open_]))
        kept = cells[open_]
        half_u, half_v = 0.5 * kept[:, 1], 0.5 * kept[:, 2]
        centres = kept[:, None, 0] + _QUARTERS[:, 0, None] * 2.0 * half_u[:, None] \
            + _QUARTERS[:, 1, None] * 2.0 * half_v[:, None]
        cells = np.stack([centres, np.repeat(half_u[:, None], 4, axis=1), np.repeat(half_v[:, None], 4, axis=1)],
                         axis=2).reshape(-1, 3, 3)
        spread = np.repeat(0.5 * spread[open_], 4)


#: Pairs whose bounding spheres are closer than this (m) are also bounded by their boxes: against a convex shape's
#: planes, against each other by the separating axes.
SAT_REACH = 0.01


def _sphere_of(vertices: np.ndarray) -> tuple[np.ndarray, float]:
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    center = 0.5 * (lo + hi)
    return center, float(np.max(np.linalg.norm(vertices - center, axis=1)))


def _geometry(element: ET.Element, where: str, base_dir: Path | None,
              package_dirs) -> tuple[object, np.ndarray, float, tuple]:
    """(fcl geometry, bounding centre, radius, drawing) of a ``<geometry>`` element."""
    fcl = _fcl()

    def numbers(text, count, name):
        try:
            values = [float(v) for v in (text or '').split()]
        except ValueError:
            values = []
        if len(values) != count or not all(math.isfinite(v) and v > 0 for v in values):
            raise RobotDescriptionError(f'{where}: {name}="{text}" must be {count} positive numbers')
        return values

    box, cylinder, sphere, mesh = (element.find(t) for t in ('box', 'cylinder', 'sphere', 'mesh'))
    if box is not None:
        size = numbers(box.get('size'), 3, 'box size')
        return fcl.Box(*size), np.zeros(3), 0.5 * math.hypot(*size), ('box', tuple(size))
    if cylinder is not None:
        (radius,) = numbers(cylinder.get('radius'), 1, 'radius')
        (length,) = numbers(cylinder.get('length'), 1, 'length')
        bound = math.hypot(radius, 0.5 * length)
        return fcl.Cylinder(radius, length), np.zeros(3), bound, ('cylinder', (radius, length))
    if sphere is not None:
        (radius,) = numbers(sphere.get('radius'), 1, 'radius')
        return fcl.Sphere(radius), np.zeros(3), radius, ('sphere', radius)
    if mesh is not None:
        uri = mesh.get('filename') or ''
        path = resolve_uri(uri, base_dir, package_dirs)
        scale = numbers(mesh.get('scale'), 3, 'scale') if mesh.get('scale') else [1.0, 1.0, 1.0]
        verts, faces = mesh_hulls.mesh_hull(path, uri, scale, where)  # cached on disk
        center, radius = _sphere_of(verts)
        return _convex(verts, faces), center, radius, ('mesh', (verts, faces))
    raise RobotDescriptionError(f'{where}: <geometry> holds none of box, cylinder, sphere, mesh')


def _origin(element: ET.Element | None, where: str) -> np.ndarray:
    if element is None:
        return np.eye(4)
    try:
        xyz = [float(v) for v in (element.get('xyz') or '0 0 0').split()]
        rpy = [float(v) for v in (element.get('rpy') or '0 0 0').split()]
    except ValueError:
        xyz = rpy = []
    if len(xyz) != 3 or len(rpy) != 3 or not all(math.isfinite(v) for v in xyz + rpy):
        raise RobotDescriptionError(f'{where}: <origin xyz rpy> must be 3 + 3 finite numbers')
    return transform(xyz, rpy)


def _joint_motion(joint, value: float) -> np.ndarray:
    out = np.eye(4)
    axis = np.asarray(joint.axis, dtype=float)
    if joint.type.value == 'prismatic':
        out[:3, 3] = axis * value
    else:
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        out[:3, :3] = np.eye(3) + math.sin(value) * k + (1 - math.cos(value)) * k @ k
    return out


class CollisionModel:
    """The collision geometry of a robot, placed by its kinematics (see the module docstring).

    Build it with :meth:`from_urdf`. Attributes: ``links`` (the links with geometry), ``notes``
    (what is not checked and why), ``disabled`` (SRDF pairs).
    """

    def __init__(self, geometries: list[_Geometry], slots: np.ndarray, kinematics, tip_links: Sequence[str],
                 self_pairs: np.ndarray, notes: Sequence[str]):
        self.geometries = geometries
        self.links = tuple(dict.fromkeys(g.link for g in geometries))
        self.slots = slots
        self.kinematics = kinematics
        self.tip_links = frozenset(tip_links)
        self.local = np.array([g.local for g in geometries]).reshape(-1, 4, 4)
        self.centers = np.array([g.center for g in geometries]).reshape(-1, 3)
        self.radii = np.array([g.radius for g in geometries], dtype=float)
        # each geometry's bounding box in its own frame: the broad phase against a scene shape's planes
        boxes = [_box_of(g.drawing) for g in geometries]
        self.box_centers = np.array([b[0] for b in boxes]).reshape(-1, 3)
        self.box_half = np.array([b[1] for b in boxes]).reshape(-1, 3)
        # a finger's pad: the geometry of its tip link and of the links fixed to it (the Allegro's distal
        # phalanx carries the tip sphere)
        tip_slot = {int(s): g.link for g, s in zip(geometries, slots) if g.link in self.tip_links}
        self.pad_tip = [tip_slot.get(int(s)) for s in slots]
        self.pad = np.array([t is not None for t in self.pad_tip], dtype=bool)
        self.self_pairs = self_pairs.reshape(-1, 2)
        self.notes = tuple(notes)
        self._scene: dict[int, tuple] = {}  # by the shape's identity: (shape, entry)
        self._content: dict[tuple[bytes, bytes], tuple] = {}  # by its vertices and faces: entry
        self._cells = [_surface_cells(g.drawing) if t is not None else None  # the pads' surfaces: depth_beyond
                       for g, t in zip(geometries, self.pad_tip)]
        self._ruled = np.array([c is not None for c in self._cells], dtype=bool)  # a box or sphere pad
        self._sphere_radius = np.array([c[2] if c is not None else 0.0 for c in self._cells], dtype=float)
        self._box_half_sizes = np.array([0.5 * np.asarray(g.drawing[1], dtype=float) if g.drawing[0] == 'box'
                                         else np.zeros(3) for g in geometries]).reshape(-1, 3)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(cls, text: str, description: UrdfDescription, kinematics, tip_links: Sequence[str],
                  base_dir: Path | None = None, package_dirs: Sequence[str | Path] = (),
                  srdf: str | Path | None = None) -> CollisionModel:
        """The collision model of a URDF's text for a robot's kinematics.

        Raises:
            RobotDescriptionError: a broken SRDF (a bad mesh or URI only leaves its link unchecked).
        """
        fcl = _fcl()
        disabled = disabled_pairs(srdf) if srdf not in (None, '') else frozenset()
        try:
            root = ET.fromstring(text)
        except ET.ParseError as exc:
            raise RobotDescriptionError(f'{description.source}: not valid XML: {exc}') from None
        nf = len(kinematics.frame_names)
        frame_of = {name: i for i, name in enumerate(kinematics.frame_names)}
        notes: list[str] = []
        geometries: list[_Geometry] = []
        slots: list[int] = []
        bare: list[str] = []
        fixed_joints: dict[str, float] = {}
        for link in root.findall('link'):
            name = link.get('name') or ''
            elements = link.findall('collision')
            if not elements:
                bare.append(name)
                continue
            try:
                path = description.path(kinematics.base_frame, name)
            except RobotDescriptionError:
                notes.append(f'link {name!r} is not below the base frame {kinematics.base_frame!r}: not checked')
                continue
            slot, body = nf, np.eye(4)
            for joint in path:
                if joint.type.moving and joint.name in frame_of:
                    slot, body = frame_of[joint.name], np.eye(4)
                    continue
                body = body @ joint.origin
                if joint.type.moving:  # a joint that moves no contact: its links are placed at a fixed value
                    value = min(max(0.0, joint.lower), joint.upper)
                    fixed_joints[joint.name] = value
                    body = body @ _joint_motion(joint, value)
            for k, element in enumerate(elements):
                where = f'{description.source}: <link name="{name}"> <collision> {k + 1}'
                try:
                    geometry = element.find('geometry')
                    if geometry is None:
                        raise RobotDescriptionError(f'{where} has no <geometry>')
                    shape, center, radius, drawing = _geometry(geometry, where, base_dir, package_dirs)
                    local = body @ _origin(element.find('origin'), where)
                except RobotDescriptionError as exc:
                    notes.append(f'{exc}: that geometry is not checked')
                    continue
                geometries.append(_Geometry(name, fcl.CollisionObject(shape, fcl.Transform()), local, center, radius,
                                            drawing))
                slots.append(slot)
        if not geometries:
            notes.insert(0, f'{description.source} has no usable <collision> elements: no collision check')
        for joint, value in fixed_joints.items():
            notes.append(f'joint {joint!r} moves no contact: its links are checked at {joint} = {value:g}')
        unknown = sorted({n for pair in disabled for n in pair if n not in description.links})
        if unknown:
            notes.append(f'the SRDF disables pairs of links the URDF does not have: {", ".join(unknown[:5])}')
        slot_arr = np.array(slots, dtype=int)
        pairs = cls._self_pairs(geometries, slot_arr, kinematics, disabled)
        tips_placed = [t for t in tip_links if t not in {g.link for g in geometries}]
        if geometries and tips_placed:
            notes.append(f'tip link(s) {", ".join(tips_placed)} have no collision geometry')
        return cls(geometries, slot_arr, kinematics, tip_links, pairs, notes)

    @staticmethod
    def _self_pairs(geometries, slots: np.ndarray, kinematics, disabled) -> np.ndarray:
        """Geometry index pairs on different, non-adjacent bodies, not disabled by the SRDF."""
        nf = len(kinematics.frame_names)
        occupied = set(int(s) for s in slots)

        def geometric_parent(slot: int) -> int:
            cur = int(kinematics.frame_parent[slot]) if slot < nf else -2
            while cur >= 0 and cur not in occupied:
                cur = int(kinematics.frame_parent[cur])
            return nf if cur == -1 else cur

        parent = {s: geometric_parent(s) for s in occupied}
        out = []
        for i in range(len(geometries)):
            for j in range(i + 1, len(geometries)):
                a, b = int(slots[i]), int(slots[j])
                if a == b or parent[a] == b or parent[b] == a:
                    continue
                if frozenset((geometries[i].link, geometries[j].link)) in disabled:
                    continue
                out.append((i, j))
        return np.array(out, dtype=int).reshape(-1, 2)

    def pad_bodies(self) -> dict[str, str]:
        """``{link: tip link}`` for the links of the fingers' pads (a tip link and the links fixed to it)."""
        return {g.link: tip for g, tip in zip(self.geometries, self.pad_tip) if tip is not None}

    # ------------------------------------------------------------------ placement
    def placements(self, q) -> np.ndarray:
        """(G, 4, 4) poses of the geometries in the base frame for one joint vector."""
        poses = self.kinematics.poses(np.asarray(q, dtype=float).reshape(1, -1))[0]
        return poses[self.slots] @ self.local

    def link_poses(self, q) -> dict[str, np.ndarray]:
        """Each link with geometry: the pose of its first geometry (markers)."""
        placed = self.placements(q)
        out: dict[str, np.ndarray] = {}
        for g, pose in zip(self.geometries, placed):
            out.setdefault(g.link, pose)
        return out

    def _shape_entry(self, shape):
        """(fcl object, convex?, bounding centre, radius, planes) of a Shape, cached by identity and by content.

        ``planes`` (F, 4): a convex shape's faces, for the broad phase (None: a shape that is not convex).
        A convex mesh is its own fcl ``Convex``; a mesh that is not, a ``BVHModel`` of its triangles.
        """
        hit = self._scene.get(id(shape))
        if hit is not None and hit[0] is shape:
            return hit[1]
        verts = np.asarray(shape.vertices, dtype=float)
        faces = np.asarray(shape.faces, dtype=np.int64)
        key = (verts.tobytes(), faces.tobytes())
        entry = self._content.get(key)
        if entry is None:
            entry = self._content[key] = self._scene_geometry(shape, verts, faces)
            if len(self._content) > 64:
                self._content.pop(next(iter(self._content)))
        if len(self._scene) > 64:
            self._scene.clear()
        self._scene[id(shape)] = (shape, entry)
        return entry

    @staticmethod
    def _scene_geometry(shape, verts: np.ndarray, faces: np.ndarray) -> tuple:
        """:meth:`_shape_entry`'s entry, made."""
        fcl = _fcl()
        used = np.unique(faces)
        if len(used) < len(verts):  # vertices no face uses: left out (they are not the solid's)
            verts, faces = verts[used], np.searchsorted(used, faces)
        planes = _planes(verts, faces)
        convex = _is_convex(verts, faces, planes)
        if not convex:  # too big for the plane test, or not convex by it: the hull decides, as it did before
            try:
                hull = _hull(verts, 'shape')
                convex = abs(float(hull.volume) - float(shape.volume)) <= 1e-6 * float(hull.volume)
            except RobotDescriptionError:
                convex = False
            if convex:
                verts, faces = np.asarray(hull.vertices, dtype=float), np.asarray(hull.faces)
                planes = _planes(verts, faces)
        if convex:
            geom = _convex(verts, faces)
        else:  # its triangles; the planes of its hull would not bound fcl's depths of a mesh from below
            planes = None
            geom = fcl.BVHModel()
            geom.beginModel(len(verts), len(faces))
            geom.addSubModel(verts, faces)
            geom.endModel()
        center, radius = _sphere_of(verts)
        return fcl.CollisionObject(geom, fcl.Transform()), convex, center, radius, planes

    def _box_gaps(self, placed: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """(P,) lower bounds of the signed distances of geometry pairs ``(i, j)``: their bounding boxes' separation.

        The separating-axis test (each box's 3 axes and their 9 cross products): along a unit axis the
        projections' gap is at most the boxes' distance (outside), and a translation that far along it
        separates them (inside); the largest over the axes bounds the geometries' signed distance from below.
        """
        rot = placed[:, :3, :3]
        centers = (rot @ self.box_centers[:, :, None])[:, :, 0] + placed[:, :3, 3]
        ra, rb = rot[i], rot[j]  # (P, 3, 3): columns the boxes' axes
        cross = np.cross(ra[:, :, :, None], rb[:, :, None, :], axis=1).reshape(len(i), 3, 9)
        axes = np.concatenate([ra, rb, cross], axis=2)  # (P, 3, 15): the candidate axes as columns
        length = np.linalg.norm(axes, axis=1)  # (P, 15): 0 for parallel edges (no axis)
        usable = length > 1e-9
        axes = axes / np.where(usable, length, 1.0)[:, None, :]
        t = axes.transpose(0, 2, 1)  # (P, 15, 3)
        reach = (np.abs(t @ ra) * self.box_half[i][:, None, :]).sum(axis=2) \
            + (np.abs(t @ rb) * self.box_half[j][:, None, :]).sum(axis=2)
        apart = np.abs((t @ (centers[j] - centers[i])[:, :, None])[:, :, 0]) - reach
        return np.max(np.where(usable, apart, -np.inf), axis=1)

    def _plane_gaps(self, placed: np.ndarray, planes: np.ndarray, rows=None) -> np.ndarray:
        """(G,) lower bounds of each placed geometry's signed distance to a convex set (its face planes).

        ``rows``: only these geometries (``placed`` then holds theirs alone).

        Every point of a geometry is in its placed bounding box, whose lowest value of ``n . x - d`` over a
        face's plane is at most any of its points'; the largest over the faces bounds the signed distance
        from below (outside: the distance; inside: a translation that far along that normal separates them).
        """
        rows = slice(None) if rows is None else rows
        rot = placed[:, :3, :3]
        centers = (rot @ self.box_centers[rows][:, :, None])[:, :, 0] + placed[:, :3, 3]
        axes = rot * self.box_half[rows][:, None, :]  # (G, 3, 3): column i = the box's half axis i
        reach = np.abs(planes[:, :3] @ axes).sum(axis=2)  # (G, F): the box's half width along each normal
        return np.max(centers @ planes[:, :3].T - planes[:, 3] - reach, axis=1)

    # ------------------------------------------------------------------ the check
    def check(self, q, shape=None, obstacles: Sequence = (), clearance: bool = True,
              pads: dict | None = None, names: Sequence[str] = ()) -> CollisionReport:
        """Every pair the grasp ``q`` must keep clear (module docstring); the smallest clearance when asked.

        Args:
            q: the joint vector.
            shape: the object (a :class:`~grasp_ik_ros.core.shapes.Shape`) or None.
            obstacles: further shapes in the base frame.
            clearance: False: only the collisions (the search's check), not the smallest clearance.
            pads: ``{tip link: (contact point (3,), sine of its pad's tilt)}`` of the fingers, for the
                pads' allowance at their contacts.
            names: the obstacles' names in the messages (default ``'obstacle k'``).
        """
        fcl = _fcl()
        if not self.geometries:
            return CollisionReport([], None, '', self.notes)
        placed = self.placements(q)
        centers = (placed[:, :3, :3] @ self.centers[:, :, None])[:, :, 0] + placed[:, :3, 3]
        pad_allowed = np.where(self.pad, PAD_TOLERANCE, TOLERANCE)
        held, held_at = [], []  # the geometries of a pad at its contact, and the contact
        for g in np.flatnonzero(self.pad) if pads else ():
            hold = pads.get(self.pad_tip[g])
            if hold is not None and np.linalg.norm(centers[g] - hold[0]) <= self.radii[g] + PAD_TOLERANCE:
                pad_allowed[g] = PAD_TOLERANCE + self.radii[g] * max(0.0, float(hold[1]))
                held.append(g)
                held_at.append(hold[0])
        strict = pad_allowed.copy()  # the object's skip: what a pad's points beyond PAD_REACH are allowed
        pad_at: dict[int, np.ndarray] = {}  # those of them reaching beyond PAD_REACH: their contact
        if held:
            gs, at = np.array(held), np.asarray(held_at, dtype=float)
            for k in np.flatnonzero(self._farthest(placed[gs], gs, at) > PAD_REACH).tolist():
                pad_at[int(gs[k])] = at[k]
                strict[gs[k]] = PAD_TOLERANCE
        # candidate pairs: (lower bound, allowed depth, geometry i, other j (>= 0) or scene entry (< 0))
        bounds, allowed, skips, first, second = [], [], [], [], []
        if len(self.self_pairs):
            i, j = self.self_pairs[:, 0], self.self_pairs[:, 1]
            gap = np.linalg.norm(centers[i] - centers[j], axis=1) - self.radii[i] - self.radii[j]
            near = np.flatnonzero(gap < SAT_REACH)
            if len(near):
                gap[near] = np.maximum(gap[near], self._box_gaps(placed, i[near], j[near]))
            bounds.append(gap)
            allowed.append(np.full(len(gap), TOLERANCE))
            skips.append(allowed[-1])
            first.append(i)
            second.append(j)
        scene = []
        if shape is not None:
            scene.append((OBJECT, shape, True))
        names = tuple(names) if len(names) == len(obstacles) else tuple(f'obstacle {k}' for k in range(len(obstacles)))
        scene += [(name, ob, False) for name, ob in zip(names, obstacles)]
        entries = []
        for s, (name, sh, is_object) in enumerate(scene):
            obj, convex, c, r, planes = self._shape_entry(sh)
            entries.append((name, obj, convex, sh, is_object, planes))
            gap = np.linalg.norm(centers - c, axis=1) - self.radii - r
            near = np.flatnonzero(gap < SAT_REACH) if planes is not None else ()
            if len(near):
                gap[near] = np.maximum(gap[near], self._plane_gaps(placed[near], planes, near))
            bounds.append(gap)
            allowed.append(pad_allowed if is_object else np.full(len(gap), TOLERANCE))
            skips.append(strict if is_object else allowed[-1])
            first.append(np.arange(len(gap)))
            second.append(np.full(len(gap), -1 - s))
        if not bounds:
            return CollisionReport([], None, '', self.notes)
        bound, allow, skip = np.concatenate(bounds), np.concatenate(allowed), np.concatenate(skips)
        fi, se = np.concatenate(first), np.concatenate(second)
        order = np.argsort(bound)
        placed_ids: set[int] = set()
        request = fcl.DistanceRequest(enable_signed_distance=True)

        def place(g: int):
            if g not in placed_ids:
                placed_ids.add(g)
                pose = placed[g]
                self.geometries[g].fcl.setTransform(fcl.Transform(pose[:3, :3], pose[:3, 3]))
            return self.geometries[g].fcl

        hits: list[CollisionHit] = []
        best: CollisionHit | None = None
        for k in order.tolist():
            lb = float(bound[k])
            if lb > 0.0 and (not clearance or (best is not None and lb >= best.distance)):
                break
            if not clearance and lb >= -skip[k]:
                continue  # the pair is at least this far apart: no collision (no clearance asked)
            g, o = int(fi[k]), int(se[k])
            if o >= 0:
                d = fcl.distance(place(g), place(o), request, fcl.DistanceResult())
                hit = CollisionHit(float(d), float(allow[k]), self.geometries[g].link, self.geometries[o].link)
            else:
                name, obj, convex, sh, is_object, planes = entries[-1 - o]
                d = self._shape_distance(place(g), obj, convex, sh, placed[g])
                hit = CollisionHit(d, float(allow[k]), self.geometries[g].link, name, True)
                if is_object and g in pad_at and -d > PAD_TOLERANCE and not hit.colliding:
                    # a pad at its contact deeper than PAD_TOLERANCE within its allowance: only near the contact
                    far = self._depth_beyond_reach(g, placed[g], pad_at[g], sh, planes)
                    if far > PAD_TOLERANCE:
                        hit = CollisionHit(-far, PAD_TOLERANCE, hit.first, name, True,
                                           f' {PAD_REACH * 1e3:.0f} mm or more from its contact')
            if hit.colliding:
                hits.append(hit)
            pad_touch = allow[k] >= PAD_TOLERANCE
            if not pad_touch and (best is None or hit.distance < best.distance):
                best = hit
        merged: dict[tuple[str, str], CollisionHit] = {}
        for h in hits:  # one line per link pair: its deepest geometry
            key = (h.first, h.second)
            if key not in merged or h.distance < merged[key].distance:
                merged[key] = h
        return CollisionReport(sorted(merged.values(), key=lambda h: h.distance),
                               None if best is None else best.distance, '' if best is None else best.pair, self.notes)

    def _farthest(self, placed: np.ndarray, gs: np.ndarray, contacts: np.ndarray) -> np.ndarray:
        """(k,) how far (m) the farthest point of each pad geometry ``gs`` (placed) is from its contact.

        A box's is the corner opposite the contact (``|(|c| + half)|``, ``c`` the contact in the box's frame), a
        sphere's its centre's distance plus its radius; a mesh pad's -inf (no rule: its tilt allowance alone, as
        before the rule).
        """
        local = np.einsum('gji,gj->gi', placed[:, :3, :3], contacts - placed[:, :3, 3])
        far = np.linalg.norm(np.abs(local) + self._box_half_sizes[gs], axis=1) + self._sphere_radius[gs]
        return np.where(self._ruled[gs], far, -np.inf)

    def _depth_beyond_reach(self, g: int, pose: np.ndarray, contact: np.ndarray, shape, planes) -> float:
        """:func:`depth_beyond` of a box or sphere ``g`` in the object (a convex one by its face planes).

        A sphere against a convex object is first bounded whole: its points beyond the reach are a cap, and each
        face plane's depth over the cap has a closed form (their least bounds the depth; enough when at most
        PAD_TOLERANCE, as on the far side of a tip pressed at its contact).
        """
        cells = self._cells[g]
        if planes is not None and cells[2]:
            bound = _cap_depth(pose[:3, 3], cells[2], contact, PAD_REACH, planes)
            if bound <= PAD_TOLERANCE:
                return bound
        if planes is not None:
            def depth(points):
                return -np.max(points @ planes[:, :3].T - planes[:, 3], axis=1)
        else:
            def depth(points):
                dist = shape.closest(points)[2]
                return np.where(shape.contains(points), dist, -dist)
        return depth_beyond(cells, pose, contact, PAD_REACH, PAD_TOLERANCE, depth)

    def _shape_distance(self, link_obj, obj, convex: bool, shape, pose: np.ndarray) -> float:
        """Signed distance of a placed link geometry to a scene shape (a non-convex one: through its triangles)."""
        fcl = _fcl()
        if convex:
            return float(fcl.distance(link_obj, obj, fcl.DistanceRequest(enable_signed_distance=True),
                                      fcl.DistanceResult()))
        result = fcl.CollisionResult()
        if fcl.collide(link_obj, obj, fcl.CollisionRequest(num_max_contacts=64, enable_contact=True), result):
            depth = max((c.penetration_depth for c in result.contacts), default=0.0)
            return -max(float(depth), TOLERANCE * 2)
        d = float(fcl.distance(link_obj, obj, fcl.DistanceRequest(), fcl.DistanceResult()))
        if bool(shape.contains(pose[:3, 3][None])[0]):  # wholly inside: no triangle crosses it
            return -max(d, TOLERANCE * 2)
        return d

    def violations(self, q, shape=None, obstacles: Sequence = (), pads: dict | None = None,
                   names: Sequence[str] = ()) -> list[str]:
        """The collisions of a grasp as sentences (empty: collision-free); the first of two links says what to do.

        Two links whose collision geometry overlaps where the real ones do not touch (a hull over a concave palm)
        fail every answer near them: the pair belongs in the SRDF's ``<disable_collisions>``.
        """
        out = []
        hint = True
        for h in self.check(q, shape, obstacles, False, pads, names).collisions:
            out.append(h.sentence())
            if hint and not h.obstacle:
                out[-1] += SELF_PAIR_HINT
                hint = False
        return out


def read_urdf_text(urdf: str | Path) -> tuple[str, Path | None]:
    """``(XML, folder for relative mesh paths)`` of a URDF path or text."""
    if isinstance(urdf, str) and urdf.lstrip().startswith('<'):
        return urdf, None
    path = Path(urdf).expanduser()
    return path.read_text(), path.resolve().parent
