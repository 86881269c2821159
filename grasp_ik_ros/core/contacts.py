"""Contact sets: the question the solver answers.

A contact set is n points on an object's surface, in the robot's base frame (metres),
each with its outward surface normal, and optionally the object's centre of mass. A planar
set (for planar robots) has (n, 2) points that must lie in z = 0 within a tolerance and may
carry the object's contour (a closed polygon); a spatial set has (n, 3) points and may carry the
object's shape (:class:`~grasp_ik_ros.core.shapes.Shape`, a closed triangle mesh). The robot says
which it needs (:attr:`grasp_ik_ros.core.robot.Robot.spatial`). Construction validates
everything and raises
:class:`~grasp_ik_ros.errors.InvalidContactsError` with a reason a person can act on
(:class:`~grasp_ik_ros.errors.InvalidShapeError` when only the shape is unusable: a caller may then
solve the contacts alone).

**One rule for the optional inputs** (the contour, the centre of mass, the shape):
:func:`with_optional_inputs` attaches each to a contact set when it is usable and otherwise ignores
it, the reason in ``meta[name]`` (``'ignored, the contacts are solved alone: ...'``); the contact
set itself is refused only for its own faults. The CLI's documents and the node's pairing
(``grasp_ik_ros.ros.inputs``) both follow it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from grasp_ik_ros.core.shapes import Shape, shape_from_dict
from grasp_ik_ros.errors import InvalidContactsError, InvalidShapeError

#: Default tolerance (m) on |z| for points of a planar contact set.
Z_TOLERANCE = 1e-3
#: Two contacts closer than this (m) are coincident.
MIN_CONTACT_SEPARATION = 1e-4
#: A normal shorter than this is treated as zero-length.
MIN_NORMAL_LENGTH = 1e-9
#: Most contacts a contact set may have (one per finger; larger sets are refused before any work).
MAX_CONTACTS = 64
#: Contours with more vertices are resampled by arc length to this many (the solve time stays bounded).
MAX_CONTOUR_VERTICES = 512
#: Largest distance (m) of a contact from the contour given with it.
CONTOUR_CONTACT_TOLERANCE = 5e-3
#: How an unusable optional input is reported (``meta[name]``, the answers): the contacts are solved without it.
IGNORED = 'ignored, the contacts are solved alone: '


def _as_array(name: str, value, width: tuple[int, ...], max_rows: int | None = None) -> np.ndarray:
    if max_rows is not None and hasattr(value, '__len__') and len(value) > max_rows:
        raise InvalidContactsError(f'{name} has {len(value)} entries; a contact set has at most {max_rows} '
                                   '(one contact per finger)')
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InvalidContactsError(f'{name} must be a list of numeric coordinates: {exc}') from None
    if arr.ndim != 2 or arr.shape[1] not in width:
        raise InvalidContactsError(
            f'{name} must have shape (k, {" or ".join(map(str, width))}), got {arr.shape}'
        )
    if not np.all(np.isfinite(arr)):
        bad = int(np.argwhere(~np.isfinite(arr))[0][0])
        raise InvalidContactsError(f'{name}[{bad}] has a NaN or infinite coordinate: {arr[bad].tolist()}')
    return arr


def polygon_signed_area(contour: np.ndarray) -> float:
    """Signed area of a closed polygon (positive when counter-clockwise)."""
    x, y = contour[:, 0], contour[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def polygon_centroid(contour: np.ndarray) -> np.ndarray:
    """Area centroid of a simple closed polygon (the object's centre of mass)."""
    x, y = contour[:, 0], contour[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum()
    if abs(area) < 1e-15:
        return contour.mean(axis=0)
    cx = ((x + xn) * cross).sum() / (6.0 * area)
    cy = ((y + yn) * cross).sum() / (6.0 * area)
    return np.array([cx, cy])


def _contour(contour, z_tolerance: float) -> tuple[np.ndarray, str]:
    """A validated (k, 2) counter-clockwise simple polygon, resampled when it is too fine; and a note."""
    raw = contour.tolist() if isinstance(contour, np.ndarray) else contour
    count = len(raw) if hasattr(raw, '__len__') else 0
    arr = _as_array('contour', raw, (2, 3))
    if arr.shape[1] == 3 and np.any(np.abs(arr[:, 2]) > z_tolerance):
        i = int(np.argmax(np.abs(arr[:, 2]) > z_tolerance))
        raise InvalidContactsError(f'contour[{i}] has z = {arr[i, 2]:.6g}, off the plane of this planar robot '
                                   f'(|z| must be <= {z_tolerance:g})')
    poly = arr[:, :2]
    if poly.shape[0] >= 2 and np.allclose(poly[0], poly[-1]):
        poly = poly[:-1]
    keep = np.concatenate(([True], np.any(np.diff(poly, axis=0) != 0.0, axis=1)))
    poly = poly[keep]  # repeated consecutive vertices
    if poly.shape[0] < 3:
        raise InvalidContactsError(
            f'contour has {poly.shape[0]} distinct vertices: a closed polygon needs at least 3'
        )
    note = ''
    if poly.shape[0] > MAX_CONTOUR_VERTICES:
        poly = _resample(poly, MAX_CONTOUR_VERTICES)
        note = f'contour resampled from {count} to {MAX_CONTOUR_VERTICES} vertices (the maximum)'
    crossing = _self_intersection(poly)
    if crossing is not None:
        raise InvalidContactsError(f'contour edges {crossing[0]} and {crossing[1]} cross: give a simple polygon '
                                   '(an outline that does not cross itself)')
    area = polygon_signed_area(poly)
    if abs(area) < 1e-10:
        raise InvalidContactsError('contour encloses no area: give a closed polygon around the object')
    if area < 0:
        poly = poly[::-1].copy()
    return np.ascontiguousarray(poly), note


def _resample(poly: np.ndarray, count: int) -> np.ndarray:
    """``count`` points equally spaced by arc length along the closed polygon."""
    closed = np.vstack([poly, poly[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    t = np.linspace(0.0, s[-1], count, endpoint=False)
    return np.stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])], axis=1)


def _self_intersection(poly: np.ndarray) -> tuple[int, int] | None:
    """The first pair of non-adjacent edges that cross, or None for a simple polygon."""
    a, b = poly, np.roll(poly, -1, axis=0)
    k = len(poly)

    def orient(start, end, point):  # sign of (end_i - start_i) x (point_j - start_i) for every pair [i, j]
        return np.sign((end[:, None, 0] - start[:, None, 0]) * (point[None, :, 1] - start[:, None, 1])
                       - (end[:, None, 1] - start[:, None, 1]) * (point[None, :, 0] - start[:, None, 0]))

    o1, o2 = orient(a, b, a), orient(a, b, b)  # edge j's ends against edge i's line
    o3, o4 = o1.T, o2.T  # edge i's ends against edge j's line
    cross = (o1 * o2 < 0) & (o3 * o4 < 0)
    i, j = np.triu_indices(k, 2)
    adjacent = (j - i == k - 1)
    hits = cross[i, j] & ~adjacent
    if np.any(hits):
        n = int(np.argmax(hits))
        return int(i[n]), int(j[n])
    return None


def contour_mismatch(poly: np.ndarray, points: np.ndarray, tolerance: float = CONTOUR_CONTACT_TOLERANCE) -> str:
    """Why a contour does not outline the contacts' object ('' when every contact is within ``tolerance`` of it)."""
    poly = np.asarray(poly, dtype=float)[:, :2]
    points = np.asarray(points, dtype=float)[:, :2]
    a, b = poly, np.roll(poly, -1, axis=0)
    e = b - a
    t = np.clip(np.einsum('pkd,kd->pk', points[:, None, :] - a[None], e) / np.maximum(np.sum(e * e, axis=1), 1e-300),
                0.0, 1.0)
    dist = np.linalg.norm(points[:, None, :] - (a[None] + t[..., None] * e[None]), axis=2).min(axis=1)
    if np.any(dist > tolerance):
        i = int(np.argmax(dist))
        return (f'contact {i} is {dist[i]:.3g} m from the contour (at most {tolerance:g} m): the contour must '
                'outline the object the contacts are on, in the same frame')
    return ''


def _com_point(com, spatial: bool) -> np.ndarray:
    """A centre of mass as a (2,) planar or (3,) spatial point.

    Raises:
        InvalidContactsError: not a finite point of 2 or 3 numbers.
    """
    try:
        c = np.asarray(com, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        c = None
    if c is None or c.shape[0] not in (2, 3) or not np.all(np.isfinite(c)):
        shown = c.tolist() if c is not None else repr(com)[:60]
        raise InvalidContactsError(f'com must be a finite point (x, y{", z" if spatial else "[, z]"}), got {shown}')
    return np.pad(c, (0, 3 - c.shape[0])) if spatial else c[:2].copy()


def with_optional_inputs(contacts: ContactSet, contour=None, com=None, shape=None,
                         tolerance: float | None = CONTOUR_CONTACT_TOLERANCE, z_tolerance: float = Z_TOLERANCE,
                         ignored: dict[str, str] | None = None) -> ContactSet:
    """The contact set with its optional inputs, by one rule: each is used if usable, else ignored with the reason.

    The centre of mass first (a usable one is kept), then the contour (planar sets) or the shape
    (spatial sets), whose centroid is the centre of mass when none was given. ``meta['com']``,
    ``meta['contour']``, ``meta['shape']`` say ``'used ...'`` or :data:`IGNORED` and the reason, for each
    input given (or named in ``ignored``: inputs a caller found unusable before, name to reason).

    Args:
        contacts: the validated contact set (without these inputs).
        contour: the object's contour (planar sets; None: not given).
        com: the object's centre of mass (None: not given).
        shape: the object's shape (spatial sets; None: not given).
        tolerance: the largest distance (m) of a contact from the contour or the shape's surface.
        z_tolerance: largest |z| of a planar contour's vertex.
        ignored: inputs already found unusable (name to reason).

    Returns:
        A new contact set; it never raises for an optional input.
    """
    meta = dict(contacts.meta)
    meta.update({name: IGNORED + reason for name, reason in (ignored or {}).items()})
    out = ContactSet(contacts.points, contacts.normals, contacts.contour, contacts.com, contacts.frame_id,
                     contacts.stamp, meta, contacts.shape)
    given_com = False
    if com is not None:
        try:
            out = out.with_com(com)
            given_com = True
            out.meta['com'] = 'used (given)'
        except InvalidContactsError as exc:
            out.meta['com'] = IGNORED + str(exc)
    if contour is not None:
        try:
            out = out.with_contour(contour, tolerance, z_tolerance, com_from_contour=not given_com)
            out.meta['contour'] = f'used ({len(out.contour)} vertices)'
        except (InvalidContactsError, InvalidShapeError) as exc:
            out.meta['contour'] = IGNORED + str(exc)
    if shape is not None:
        try:
            out = out.with_shape(shape, tolerance, com_from_shape=not given_com)
            out.meta['shape'] = f'used ({len(out.shape.faces)} triangles)'
        except (InvalidContactsError, InvalidShapeError) as exc:
            out.meta['shape'] = IGNORED + str(exc)
    return out


def ignored_inputs(contacts: ContactSet) -> list[str]:
    """One line per optional input the contact set ignored: ``'the contour is ignored, ...: reason'``."""
    names = {'com': 'centre of mass', 'contour': 'contour', 'shape': 'shape'}
    return [f'the {label} is {contacts.meta[name]}' for name, label in names.items()
            if str(contacts.meta.get(name, '')).startswith(IGNORED)]


#: Appended to the reason of a set no assignment reaches when its normals all point towards the contacts' centre.
INWARD_HINT = ("; the contact normals all point towards the contacts' centre: the convention is the object surface's "
               'outward normals (away from the object); unless the fingers press outwards from inside it, flip them')


def normals_face_inward(contacts: ContactSet) -> bool:
    """True when every contact's normal points towards the contacts' centroid (two contacts or more).

    Outward surface normals of an object held from outside point away from it, so away from the
    centroid of the contacts on it: a set whose normals all point towards it was most likely given
    the inward normals (or is held from inside, the fingers pressing outwards).
    """
    pts = np.asarray(contacts.points, dtype=float)
    if len(pts) < 2:
        return False
    towards = np.sum(np.asarray(contacts.normals, dtype=float) * (pts.mean(axis=0) - pts), axis=1)
    return bool(np.all(towards > 0.0))


def _check_separation(pts: np.ndarray) -> None:
    """Refuse two contacts closer than :data:`MIN_CONTACT_SEPARATION`."""
    if pts.shape[0] > 1:
        d = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
        d[np.diag_indices_from(d)] = np.inf
        if d.min() < MIN_CONTACT_SEPARATION:
            i, j = np.unravel_index(np.argmin(d), d.shape)
            raise InvalidContactsError(
                f'contacts {min(i, j)} and {max(i, j)} coincide (distance {d.min():.3g} m): '
                f'contacts must be at least {MIN_CONTACT_SEPARATION:g} m apart'
            )


@dataclass(frozen=True)
class ContactSet:
    """n contact points with outward normals, in the robot's base frame (metres; planar or spatial).

    Use :meth:`create` to build one from untrusted data; it validates and normalizes.

    Attributes:
        points: (n, d) contact positions in the base frame (d = 2 planar, 3 spatial).
        normals: (n, d) unit outward surface normals.
        contour: (k, 2) object contour, counter-clockwise, not repeating the first vertex;
            or None when unknown.
        com: (d,) object centre of mass (area centroid of the contour, volume centroid of the
            shape, or as given); or None.
        frame_id: the frame the points are expressed in.
        stamp: time of the contact set in seconds (ROS header stamp), or None.
        shape: the object's closed triangle mesh (spatial sets only, same frame); or None.
    """

    points: np.ndarray
    normals: np.ndarray
    contour: np.ndarray | None = None
    com: np.ndarray | None = None
    frame_id: str = 'base_link'
    stamp: float | None = None
    meta: dict = field(default_factory=dict, compare=False)
    shape: Shape | None = field(default=None, compare=False)

    @property
    def n(self) -> int:
        """Number of contacts."""
        return int(self.points.shape[0])

    @classmethod
    def create(
        cls,
        points,
        normals,
        contour=None,
        com=None,
        frame_id: str = 'base_link',
        stamp: float | None = None,
        z_tolerance: float = Z_TOLERANCE,
        meta: dict | None = None,
        spatial: bool = False,
        contour_tolerance: float | None = None,
        shape: Shape | dict | None = None,
    ) -> ContactSet:
        """Validate and build a contact set.

        A planar set (the default, for planar robots) keeps x and y and refuses |z| beyond
        ``z_tolerance``; a spatial set keeps (n, 3) points and normals (2-D input gets z = 0).

        Args:
            points: (n, 2) or (n, 3) positions; for a planar set z must be within ``z_tolerance`` of 0.
            normals: (n, 2) or (n, 3) outward normals (any non-zero length; normalized here).
            contour: optional (k, 2) or (k, 3) closed polygon, k >= 3; re-oriented to
                counter-clockwise; a repeated closing vertex is dropped.
            com: optional (2,) or (3,) centre of mass; defaults to the contour's centroid.
            frame_id: frame of the coordinates.
            stamp: optional time in seconds.
            z_tolerance: largest accepted |z| for a planar contact set.
            meta: free-form information carried along (not compared).
            spatial: keep the contacts in 3-D (for spatial robots); a contour is then refused.
            contour_tolerance: when given (m; :data:`CONTOUR_CONTACT_TOLERANCE` is the inputs' default),
                refuse a contour (or shape) whose outline passes farther than this from a contact: the
                outline of another object, or one in another frame. None: not checked (trusted data).
            shape: optional object shape of a spatial set (a :class:`~grasp_ik_ros.core.shapes.Shape`
                or its JSON form, :func:`~grasp_ik_ros.core.shapes.shape_from_dict`) in ``frame_id``;
                ``com`` defaults to its volume centroid.

        Raises:
            InvalidContactsError: on any malformed input, with the reason.
            InvalidShapeError: when only the shape is unusable (malformed, another frame, not at the
                contacts, or given with a planar set).
        """
        pts = _as_array('points', points, (2, 3), MAX_CONTACTS)
        nrm = _as_array('normals', normals, (2, 3), MAX_CONTACTS)
        if pts.shape[0] == 0:
            raise InvalidContactsError('the contact set is empty: give at least one point')
        if nrm.shape[0] != pts.shape[0]:
            raise InvalidContactsError(
                f'{pts.shape[0]} points but {nrm.shape[0]} normals: give one outward normal per point'
            )
        if spatial:
            made = cls._spatial(pts, nrm, contour, com, frame_id, stamp, meta)
            return made if shape is None else made.with_shape(shape, contour_tolerance, com is None)
        if shape is not None:
            raise InvalidShapeError('a shape is a 3-D object for spatial contact sets: a planar set takes a contour')
        for name, arr in (('points', pts), ('normals', nrm)):
            if arr.shape[1] == 3:
                off = np.abs(arr[:, 2]) > z_tolerance
                if np.any(off):
                    i = int(np.argmax(off))
                    raise InvalidContactsError(
                        f'{name}[{i}] has z = {arr[i, 2]:.6g}, off the plane of this planar robot '
                        f'(|z| must be <= {z_tolerance:g})'
                    )
        pts = np.ascontiguousarray(pts[:, :2])
        nrm = np.ascontiguousarray(nrm[:, :2])
        lengths = np.linalg.norm(nrm, axis=1)
        if np.any(lengths < MIN_NORMAL_LENGTH):
            i = int(np.argmin(lengths))
            raise InvalidContactsError(
                f'normals[{i}] has zero length in the x-y plane: give a non-zero outward normal'
            )
        nrm = nrm / lengths[:, None]
        _check_separation(pts)
        poly = None
        meta = dict(meta or {})
        if contour is not None:
            poly, note = _contour(contour, z_tolerance)
            if note:
                meta['contour_note'] = note
            if contour_tolerance is not None:
                reason = contour_mismatch(poly, pts, contour_tolerance)
                if reason:
                    raise InvalidContactsError(reason)
        centre = None
        if com is not None:
            centre = _com_point(com, spatial=False)
        elif poly is not None:
            centre = polygon_centroid(poly)
        if stamp is not None and not np.isfinite(stamp):
            raise InvalidContactsError(f'stamp must be finite, got {stamp}')
        return cls(pts, nrm, poly, centre, str(frame_id), stamp, meta)

    @classmethod
    def _spatial(cls, pts, nrm, contour, com, frame_id, stamp, meta) -> ContactSet:
        """The spatial case of :meth:`create` (points and normals already (n, 2|3) finite arrays)."""
        if contour is not None:
            raise InvalidContactsError('a contour is a planar object outline: a spatial contact set takes none')
        pts = np.ascontiguousarray(np.pad(pts, ((0, 0), (0, 3 - pts.shape[1]))))
        nrm = np.pad(nrm, ((0, 0), (0, 3 - nrm.shape[1])))
        lengths = np.linalg.norm(nrm, axis=1)
        if np.any(lengths < MIN_NORMAL_LENGTH):
            i = int(np.argmin(lengths))
            raise InvalidContactsError(f'normals[{i}] has zero length: give a non-zero outward normal')
        nrm = np.ascontiguousarray(nrm / lengths[:, None])
        _check_separation(pts)
        centre = _com_point(com, spatial=True) if com is not None else None
        if stamp is not None and not np.isfinite(stamp):
            raise InvalidContactsError(f'stamp must be finite, got {stamp}')
        return cls(pts, nrm, None, centre, str(frame_id), stamp, dict(meta or {}))

    def with_shape(self, shape: Shape | dict, tolerance: float | None = None, com_from_shape: bool = True
                   ) -> ContactSet:
        """This spatial set with the object's shape (and, by default, its volume centroid as the COM).

        Args:
            shape: a :class:`~grasp_ik_ros.core.shapes.Shape` or its JSON form (in this set's frame when
                it names none).
            tolerance: when given (m), refuse a shape whose surface is farther than this from a contact.
            com_from_shape: replace the centre of mass by the shape's volume centroid.

        Raises:
            InvalidShapeError: the shape is malformed, in another frame, not at the contacts, or this set is planar.
        """
        if not self.spatial:
            raise InvalidShapeError('a shape is a 3-D object for spatial contact sets: a planar set takes a contour')
        if isinstance(shape, dict):
            shape = shape_from_dict(shape, self.frame_id)
        if not isinstance(shape, Shape):
            raise InvalidShapeError(f'shape must be a Shape or its JSON form, got {type(shape).__name__}')
        if shape.frame_id != self.frame_id:
            raise InvalidShapeError(f'the shape is in frame "{shape.frame_id}" but the contacts are in '
                                    f'"{self.frame_id}": give both in the same frame (no transform is looked up)')
        if tolerance is not None:
            dist = shape.closest(self.points)[2]
            if np.any(dist > tolerance):
                i = int(np.argmax(dist))
                raise InvalidShapeError(f'contact {i} is {dist[i]:.3g} m from the surface of the shape (at most '
                                        f'{tolerance:g} m): the shape must be the object the contacts are on, '
                                        'in the same frame')
        com = shape.centroid if com_from_shape or self.com is None else self.com
        return ContactSet(self.points, self.normals, None, com, self.frame_id, self.stamp, self.meta, shape)

    def with_contour(self, contour, tolerance: float | None = None, z_tolerance: float = Z_TOLERANCE,
                     com_from_contour: bool = True) -> ContactSet:
        """This planar set with the object's contour (and, by default, its area centroid as the COM).

        Args:
            contour: (k, 2) or (k, 3) closed polygon, checked as :meth:`create` checks one.
            tolerance: when given (m), refuse a contour that passes farther than this from a contact.
            z_tolerance: largest accepted |z| of a vertex.
            com_from_contour: replace the centre of mass by the contour's area centroid.

        Raises:
            InvalidContactsError: the contour is unusable (fewer than 3 vertices, a NaN, off the plane,
                crossing edges, no area, away from the contacts) or this set is spatial.
        """
        if self.spatial:
            raise InvalidContactsError('a contour is a planar object outline: a spatial contact set takes none '
                                       '(give its shape)')
        poly, note = _contour(contour, z_tolerance)
        if tolerance is not None:
            reason = contour_mismatch(poly, self.points, tolerance)
            if reason:
                raise InvalidContactsError(reason)
        meta = dict(self.meta)
        if note:
            meta['contour_note'] = note
        com = polygon_centroid(poly) if com_from_contour or self.com is None else self.com
        return ContactSet(self.points, self.normals, poly, com, self.frame_id, self.stamp, meta, self.shape)

    def with_com(self, com) -> ContactSet:
        """This set with the object's centre of mass ((2,) or (3,); a planar set keeps x and y).

        Raises:
            InvalidContactsError: not a finite point of 2 or 3 coordinates.
        """
        return ContactSet(self.points, self.normals, self.contour, _com_point(com, self.spatial), self.frame_id,
                          self.stamp, dict(self.meta), self.shape)

    @property
    def spatial(self) -> bool:
        """True for a 3-D contact set (points (n, 3))."""
        return self.points.shape[1] == 3

    def require_count(self, n_fingers: int) -> None:
        """Raise unless there is exactly one contact per finger."""
        if self.n != n_fingers:
            raise InvalidContactsError(
                f'{self.n} contacts given but the hand has {n_fingers} fingers: '
                f'give exactly {n_fingers} contact points (one per finger)'
            )

    def permuted(self, order) -> ContactSet:
        """The same contacts, reordered: new[i] = old[order[i]]."""
        order = np.asarray(order, dtype=int)
        return ContactSet(self.points[order], self.normals[order], self.contour, self.com,
                          self.frame_id, self.stamp, self.meta, self.shape)

    def to_dict(self) -> dict:
        """JSON-friendly form (the CLI's contacts-file format)."""
        out = {
            'frame_id': self.frame_id,
            'points': [[float(v) for v in p] + [0.0] * (3 - len(p)) for p in self.points],
            'normals': [[float(v) for v in p] + [0.0] * (3 - len(p)) for p in self.normals],
        }
        if self.contour is not None:
            out['contour'] = [[float(x), float(y)] for x, y in self.contour]
        if self.com is not None:
            out['com'] = [float(v) for v in self.com]
        if self.stamp is not None:
            out['stamp'] = float(self.stamp)
        if self.shape is not None:
            out['shape'] = self.shape.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: dict, default_frame: str = 'base_link', **kwargs) -> ContactSet:
        """Build from the CLI's contacts-file format (see README); ``frame_id`` defaults to ``default_frame``.

        ``kwargs`` go to :meth:`create` (e.g. ``spatial=True``, ``contour_tolerance=...``); an optional
        ``"shape"`` (:func:`~grasp_ik_ros.core.shapes.shape_from_dict`) is passed as ``shape``.
        """
        if not isinstance(data, dict):
            raise InvalidContactsError('a contacts document must be a JSON object with "points" and "normals"')
        missing = [k for k in ('points', 'normals') if k not in data]
        if missing:
            raise InvalidContactsError(f'contacts document lacks {", ".join(missing)}: '
                                       'give "points" [[x, y, z], ...] and "normals" [[x, y, z], ...]')
        if data.get('shape') is not None and 'shape' not in kwargs:
            kwargs['shape'] = data['shape']
        return cls.create(data['points'], data['normals'], data.get('contour'), data.get('com'),
                          data.get('frame_id', default_frame), data.get('stamp'), **kwargs)
