"""What a demonstrator's choice may depend on: general descriptors of a grasp, seen from the robot.

Every descriptor is order-free (it does not change when the contacts are listed in another order)
and computed the same way for an example and for a query, so a model learnt on the examples
applies to a query. The descriptors are grouped by what they describe (:data:`GROUPS`); the
preference model (:mod:`~grasp_ik_ros.core.preferences.model`) chooses, on the examples, which
groups a demonstrator's choices follow and how much.

==============  =======================================================================================
group           columns
==============  =======================================================================================
``features``    the paper's features (Sec. IV-A), order-free: the global ones, and each local one's
                values sorted over the contacts
``place``       where the grasp is in the robot's base frame: the contacts' centroid (x, y, z), metres
``bearing``     the direction of the grasp from the base: cos and sin of its azimuth, its elevation
``reach``       how far the grasp is from the base: the centroid's horizontal distance from the base's
                z axis and its distance from the base's origin, metres
``size``        log of the contacts' largest pairwise distance; log of the object's extents along its
                principal axes (a 3-D shape) or of the square root of its area (a contour)
``form``        the feature set's form descriptors (3-D shapes: elongation, flatness, fill, ...); for a
                planar contour (:func:`contour_form`): elongation, concavity, compactness, sharpness
``normals``     the contacts' outward normals seen from the robot (radial, left, up), sorted per axis
==============  =======================================================================================

The object class, when the examples carry one, is a separate input of the model: a query carries
none, so the model predicts it from the query's other descriptors.

The *side pattern* of a finger assignment (:func:`side_patterns`) is what an assignment looks like
seen from the robot: each finger's contact direction from the contacts' centroid in the robot's
egocentric frame (towards the grasp from the base, left of that, up), scaled to unit RMS length.
A habit such as "the thumb on the left" is a constant side pattern whatever the object's size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet, polygon_signed_area

__all__ = ['GROUPS', 'Descriptors', 'contour_form', 'describe', 'egocentric', 'side_directions', 'side_patterns']

#: The descriptor groups, in the order of the module docstring's table.
GROUPS = ('features', 'place', 'bearing', 'reach', 'size', 'form', 'normals')

#: A centroid nearer than this (m) to the base's vertical axis has no azimuth: the frame's x axis is taken.
MIN_RADIAL = 1e-9


@dataclass(frozen=True)
class Descriptors:
    """One contact set's descriptor groups.

    Attributes:
        values: group -> ``(d_g,)`` raw values (0 where missing).
        masks: group -> ``(d_g,)`` which values are known.
    """

    values: dict[str, np.ndarray]
    masks: dict[str, np.ndarray]


def _points3(points) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.shape[1] == 2:
        out = np.zeros((p.shape[0], 3))
        out[:, :2] = p
        return out
    return p


def _known(size: int) -> np.ndarray:
    """``(size,)`` True (a read-only array shared by the calls: a mask of values always known)."""
    mask = _KNOWN.get(size)
    if mask is None:
        mask = _KNOWN[size] = np.ones(size, dtype=bool)
        mask.flags.writeable = False
    return mask


_KNOWN: dict[int, np.ndarray] = {}


def egocentric(centre) -> np.ndarray:
    """``(3, 3)`` rows: radial (from the base's z axis towards ``centre``, horizontal), left, up."""
    x, y = float(centre[0]), float(centre[1])
    length = math.hypot(x, y)
    x, y = (x / length, y / length) if length > MIN_RADIAL else (1.0, 0.0)
    return np.array((x, y, 0.0, -y, x, 0.0, 0.0, 0.0, 1.0)).reshape(3, 3)


def _size(contacts: ContactSet, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    diff = points[:, None, :] - points[None, :, :]
    spread = float(np.sqrt((diff ** 2).sum(axis=2).max()))
    values = np.zeros(4)
    mask = np.zeros(4, dtype=bool)
    values[0], mask[0] = np.log(max(spread, 1e-6)), True
    if contacts.shape is not None:
        v = np.asarray(contacts.shape.vertices, dtype=float)
        centred = v - _SUM(v, 0) / len(v)  # (v.mean(axis=0) and np.ptp without their wrappers: the same values)
        _, _, axes = np.linalg.svd(centred, full_matrices=False)
        along = centred @ axes.T
        extents = np.sort(np.maximum.reduce(along, 0) - np.minimum.reduce(along, 0))[::-1]
        values[1:4] = np.log(np.maximum(extents, 1e-6))
        mask[1:4] = True
    elif contacts.contour is not None:
        values[1] = 0.5 * np.log(max(abs(polygon_signed_area(contacts.contour)), 1e-12))
        mask[1] = True
    return values, mask


def describe(contacts: ContactSet, feature_values=None, feature_set=None, groups=GROUPS) -> Descriptors:
    """The descriptor groups of one contact set (module docstring); only ``groups`` are computed.

    Args:
        contacts: the contact set (any order), in the robot's base frame.
        feature_values: its paper features as ``(local (n, f_L), global (f_G,), local_mask, global_mask)``,
            or None (the ``features`` and ``form`` groups are then missing).
        feature_set: the feature set the values come from (its ``form_names`` pick the ``form`` group).
        groups: the groups to compute (names of :data:`GROUPS`; others are ignored).
    """
    points = _points3(contacts.points)
    return _describe(contacts, points, points.sum(axis=0) / len(points), None, feature_values, feature_set, groups)


def _describe(contacts: ContactSet, points: np.ndarray, centre: np.ndarray, frame, feature_values, feature_set,
              groups) -> Descriptors:
    """:func:`describe` of the contacts' points as ``(n, 3)``, their mean and (or None) its :func:`egocentric` frame."""
    cx, cy, cz = centre.tolist()
    values: dict[str, np.ndarray] = {}
    masks: dict[str, np.ndarray] = {}
    if 'place' in groups:
        values['place'] = centre
        masks['place'] = _known(3)
    if 'bearing' in groups:
        radial = math.hypot(cx, cy)
        az = math.atan2(cy, cx)
        values['bearing'] = np.array([math.cos(az), math.sin(az), math.atan2(cz, max(radial, 1e-9))])
        masks['bearing'] = _known(3)
    if 'reach' in groups:
        values['reach'] = np.array([math.hypot(cx, cy), math.sqrt(float(centre.dot(centre)))])  # (np.linalg.norm's)
        masks['reach'] = _known(2)
    if 'size' in groups:
        values['size'], masks['size'] = _size(contacts, points)
    if 'normals' in groups:
        frame = egocentric(centre) if frame is None else frame
        values['normals'] = np.sort(_points3(contacts.normals) @ frame.T, axis=0).T.reshape(-1)
        masks['normals'] = _known(len(values['normals']))
    planar = not getattr(feature_set, 'form_names', ())  # a planar feature set: the contour's form (4 columns always)
    if 'features' in groups or ('form' in groups and not planar):
        _paper_features(values, masks, feature_values, feature_set)
    if 'form' in groups and planar:
        form = (contour_form(np.asarray(contacts.contour, dtype=float)[:, :2]) if contacts.contour is not None
                else np.full(4, np.nan))
        masks['form'] = np.isfinite(form)
        values['form'] = np.where(masks['form'], form, 0.0)
    return Descriptors(values, masks)


def _paper_features(values: dict, masks: dict, feature_values, feature_set) -> None:
    """The ``features`` and ``form`` groups from the paper's features (empty without them)."""
    if feature_values is not None:
        local, glob, local_mask, global_mask = feature_values
        form_cols, other = _form_columns(tuple(getattr(feature_set, 'global_names', ())),
                                         tuple(getattr(feature_set, 'form_names', ())), len(glob))
        sorted_local = np.sort(np.asarray(local, dtype=float), axis=0).T.reshape(-1)
        local_known = np.repeat(np.asarray(local_mask, dtype=bool), local.shape[0])
        values['features'] = np.concatenate([np.asarray(glob, dtype=float)[other], sorted_local])
        masks['features'] = np.concatenate([np.asarray(global_mask, dtype=bool)[other], local_known])
        values['form'] = np.asarray(glob, dtype=float)[form_cols]
        masks['form'] = np.asarray(global_mask, dtype=bool)[form_cols]
    else:
        values['features'] = np.zeros(0)
        masks['features'] = np.zeros(0, dtype=bool)
        values['form'] = np.zeros(0)
        masks['form'] = np.zeros(0, dtype=bool)


def _form_columns(names: tuple, form_names: tuple, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Which of ``count`` global features are the form's, and the others (indices; made once a feature set)."""
    key = (names, form_names, count)
    cols = _FORM_COLUMNS.get(key)
    if cols is None:
        form = [names.index(f) for f in form_names if f in names]
        cols = _FORM_COLUMNS[key] = (np.array(form, dtype=int), np.array([c for c in range(count) if c not in form],
                                                                         dtype=int))
    return cols


_FORM_COLUMNS: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

#: A contour's turn sharper than this (rad) is a corner (:func:`contour_form`'s sharpness).
CORNER_TURN = math.radians(20.0)
_NAN4 = (math.nan,) * 4
#: ``x.sum()`` without ndarray's wrapper (the same reduction).
_SUM = np.add.reduce
#: Contours of at most this many vertices are described in plain floats (numpy's per-call cost dominates).
SMALL_CONTOUR = 24


def contour_form(contour: np.ndarray) -> np.ndarray:
    """``(4,)`` a planar contour's form, independent of its size, place and sampling (NaN where undefined).

    * elongation: ``sqrt(l2 / l1)`` of the second moments of its area (1: as round as a disc or a square);
    * concavity: the share of its turning made the other way round (0: convex; an L shape 1/6);
    * compactness: ``4 pi A / P^2`` (1: a disc; a square 0.79, a triangle 0.60);
    * sharpness: the share of its turning made at corners (turns sharper than :data:`CORNER_TURN`):
      1 for a polygon, 0 for a smooth outline, however finely either is sampled.
    """
    c = np.asarray(contour, dtype=float)
    if len(c) < 3:
        return np.array(_NAN4)
    if len(c) <= SMALL_CONTOUR:
        return np.array(_contour_form_small(c.tolist()))
    e = np.concatenate((c[1:], c[:1])) - c  # the edges, of the coordinates given (the turns' signs are theirs)
    ex, ey = e[:, 0], e[:, 1]
    p = c - _SUM(c, 0) / len(c)  # (translation-free: the area's moments about the vertices' mean)
    pn = np.concatenate((p[1:], p[:1]))  # the next vertex
    x, y, xn, yn = p[:, 0], p[:, 1], pn[:, 0], pn[:, 1]
    cross = x * yn - xn * y
    lengths = np.sqrt(ex * ex + ey * ey)
    s = p + pn
    # the second moments' sums in one product (the polygon's exact ones, by its triangles from the mean)
    terms = np.empty((len(c), 5))  # (np.column_stack's columns, filled in place)
    terms[:, :2] = s
    terms[:, 2:4] = p * p + p * pn + pn * pn
    terms[:, 4] = s[:, 0] * s[:, 1] + x * y + xn * yn
    sx, sy, qx, qy, qxy = (cross @ terms).tolist()
    perimeter = float(_SUM(lengths))
    a = float(_SUM(cross)) / 2.0  # the signed area
    area = abs(a)
    if area <= 1e-12 or perimeter <= 0.0:
        return np.array(_NAN4)
    cx, cy = sx / (6.0 * a), sy / (6.0 * a)
    ixx = qx / (12.0 * a) - cx * cx
    iyy = qy / (12.0 * a) - cy * cy
    ixy = qxy / (24.0 * a) - cx * cy
    mid, half = 0.5 * (ixx + iyy), math.hypot(0.5 * (ixx - iyy), ixy)
    low, high = mid - half, mid + half  # the eigenvalues of the symmetric 2 x 2
    elongation = math.sqrt(max(low, 0.0) / high) if high > 0 else math.nan
    compact = 4.0 * math.pi * area / (perimeter * perimeter)
    keep = lengths > 1e-12
    heading = np.arctan2(ey[keep], ex[keep]) if not keep.all() else np.arctan2(ey, ex)
    turn = (np.concatenate((heading[1:], heading[:1])) - heading + math.pi) % (2.0 * math.pi) - math.pi
    if a < 0:
        turn = -turn
    size = np.abs(turn)
    total = float(_SUM(size))
    if total > 0:
        concave = float(_SUM(size[turn < 0])) / total
        sharp = float(_SUM(size[size > CORNER_TURN])) / total
    else:
        concave = sharp = math.nan
    return np.array((elongation, concave, compact, sharp))


def _contour_form_small(c):
    """:func:`contour_form` of a few vertices (a list of pairs) in plain floats: the same operations."""
    m = len(c)
    mx = sum(p[0] for p in c) / m
    my = sum(p[1] for p in c) / m
    xs = [p[0] - mx for p in c]
    ys = [p[1] - my for p in c]
    ox = [p[0] for p in c]
    oy = [p[1] for p in c]
    a2 = sx = sy = qx = qy = qxy = perimeter = 0.0
    headings = []
    for i in range(m):
        x, y = xs[i], ys[i]
        xn, yn = xs[(i + 1) % m], ys[(i + 1) % m]
        cross = x * yn - xn * y
        a2 += cross
        s0, s1 = x + xn, y + yn
        sx += s0 * cross
        sy += s1 * cross
        qx += (x * x + x * xn + xn * xn) * cross
        qy += (y * y + y * yn + yn * yn) * cross
        qxy += (s0 * s1 + x * y + xn * yn) * cross
        j = (i + 1) % m
        ex, ey = ox[j] - ox[i], oy[j] - oy[i]  # (the edges of the given coordinates, as the headings' test needs)
        length = math.sqrt(ex * ex + ey * ey)
        perimeter += length
        if length > 1e-12:
            headings.append(math.atan2(ey, ex))
    a = a2 / 2.0
    area = abs(a)
    if area <= 1e-12 or perimeter <= 0.0:
        return _NAN4
    cx, cy = sx / (6.0 * a), sy / (6.0 * a)
    ixx = qx / (12.0 * a) - cx * cx
    iyy = qy / (12.0 * a) - cy * cy
    ixy = qxy / (24.0 * a) - cx * cy
    mid, half = 0.5 * (ixx + iyy), math.hypot(0.5 * (ixx - iyy), ixy)
    low, high = mid - half, mid + half
    elongation = math.sqrt(max(low, 0.0) / high) if high > 0 else math.nan
    compact = 4.0 * math.pi * area / (perimeter * perimeter)
    k = len(headings)
    total = concave = sharp = 0.0
    for i in range(k):
        turn = (headings[(i + 1) % k] - headings[i] + math.pi) % (2.0 * math.pi) - math.pi
        if a < 0:
            turn = -turn
        size = abs(turn)
        total += size
        if turn < 0:
            concave += size
        if size > CORNER_TURN:
            sharp += size
    if total > 0:
        return (elongation, concave / total, compact, sharp / total)
    return (elongation, math.nan, compact, math.nan)


def side_directions(points, orderings: np.ndarray) -> np.ndarray:
    """``(P, n, 3)`` each ordering's side directions: finger i's contact ``ordering[i]`` seen from the centroid.

    In :func:`egocentric` axes, the whole pattern scaled to unit RMS length (module docstring); zeros when
    the contacts coincide.
    """
    p = _points3(points)
    centre = p.sum(axis=0) / len(p)
    return _side_directions(p, centre, egocentric(centre), orderings)


def _side_directions(p: np.ndarray, centre: np.ndarray, frame: np.ndarray, orderings: np.ndarray) -> np.ndarray:
    """:func:`side_directions` of ``(n, 3)`` points, their mean and its :func:`egocentric` frame."""
    d = (p - centre) @ frame.T
    rms = math.sqrt(float(_SUM(d * d, None)) / len(d))  # (ndarray.sum's reduction)
    d = d / rms if rms > 1e-12 else np.zeros_like(d)
    return d[np.asarray(orderings, dtype=int)]


def side_patterns(points, orderings: np.ndarray) -> np.ndarray:
    """``(P, n * 3)`` the side pattern of each ordering of the contacts (:func:`side_directions`, flattened)."""
    d = side_directions(points, orderings)
    return d.reshape(len(d), -1)
