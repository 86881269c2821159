"""Grasp features (paper Sec. IV-A, generalized to surfaces): what the example database compares.

The paper takes its features from earlier work; these are this package's definitions. Any
:class:`FeatureSet` can replace them (the paper asks only that features be fast and tell grasp
types apart). The default, :class:`ContourFeatures`, with scales r_1..r_K (default 0.01, 0.02,
0.04 m), gives f_L = 1 + K local features per contact and f_G = 1 + K global features per set.

The definition (any dimension d = 2, 3). Contacts p_1..p_n (base frame, metres) on the surface
S of an object (a contour in 2-D, a closed mesh in 3-D) with centre of mass c. Each p_i is
replaced for the convexity by its projection q_i onto S (its nearest surface point; q_i = p_i
on the surface); the distances and angles use p_i as given. For a scale r, the patch
D(q_i, r) is the part of S within geodesic distance r of q_i, its boundary dD(q_i, r) the points
at geodesic distance exactly r, and N(q_i, r) = integral over D of n dA its vector area
(:mod:`grasp_ik_ros.core.surface`). The plane (a line in 2-D) fitted to dD by least squares
passes through the boundary's centroid m_ik with unit normal u_ik, oriented so that
``u_ik . N(q_i, r_k) > 0`` (outward): the *estimated normal* at scale r_k.

Local features of contact i:

* ``com_distance``: ``l_0 = |p_i - c|``.
* ``convexity_r<r_k>``: ``l_k = ((q_i - m_ik) . u_ik) / r_k``, the signed distance of q_i from
  the fitted plane over r_k: positive where the surface bulges out, 0 on a flat patch, negative
  in a concavity. On a circle or a sphere of radius R it is ``R (1 - cos(r_k / R)) / r_k``.

Global features of the set, with h the centre of the contacts' convex hull (its volume centroid
when it has volume, else the area centroid of the hull polygon, else the mean of the contacts;
:func:`~grasp_ik_ros.core.geometry.hull_centre` in 2-D, :func:`~grasp_ik_ros.core.surface.hull_centre_3d`):

* ``hull_com_distance``: ``g_0 = |h - c|``.
* ``normal_angle_r<r_k>``: ``g_k = (1 / |I|) sum_{i in I} angle(u_ik, h - p_i)``, the mean angle
  in [0, pi] between the estimated normals and the lines to h (``atan2(|u x v|, u . v)``); I holds
  the contacts with ``|h - p_i| > 1e-9`` m.

The planar case is this definition with d = 2 (what :meth:`ContourFeatures.compute` evaluates in
closed form, and :meth:`ContourFeatures.compute_general` literally; they agree to 1e-12 on the
shipped examples, test/core/test_surface_features.py). With gamma(s) the contour point at arc
length s (CCW, modulo the perimeter) and s_i that of q_i, the geodesic distance along a contour
is the arc length, so dD is the two *chord ends* ``a = gamma(s_i - r_k)`` and
``b = gamma(s_i + r_k)``; the line fitted to two points is the line through them, the chord,
with m_ik = (a + b) / 2 and normal +-perp(b - a) / |b - a|, ``perp(x, y) = (y, -x)``; the vector
area of the arc is ``N = perp(b - a)`` (n = perp(t) integrated along the arc), so the outward
normal is ``u_ik = perp(b - a) / |b - a|``, to the right of the CCW direction of travel; and as
``(b - a) . u_ik = 0``, ``l_k = ((q_i - a) . u_ik) / r_k``. At a right-angle corner this is
``+1/sqrt(2)``, at a right-angle inner corner ``-1/sqrt(2)``; always in [-1, 1]. For 3 contacts h
is the triangle's centroid.

Missing data (never a silent substitute; a missing feature's value is 0.0 and its mask False,
:meth:`ContourFeatures.missing` names them):

* No surface (no contour, no shape): the convexity features are missing; the normal-angle
  features use the contact normals given with the contact set instead of the estimated ones, so
  all K of them are equal.
* No centre of mass (no contour, shape or COM given): ``com_distance`` and ``hull_com_distance``
  are missing.
* No contact has a direction to h (e.g. a single contact): the normal-angle features are missing.

Degenerate geometry does not divide by zero: when dD does not span a line (2-D: a chord shorter
than 1e-12 m, only possible when 2 r_k is a multiple of the perimeter) or a plane (3-D), u_ik
is N / |N|, or the surface normal at q_i when N vanishes; the scales are validated positive, so
the division by r_k is safe. Values are always finite.

Spatial grasps (:class:`SurfaceFeatures`, the default for 3-D examples, :func:`default_features`): the
definition above plus what a 3-D demonstrator's habits depend on and the above leaves out -- the
object's shape as a whole, and where each contact lies as seen from the robot (the definitions
above are invariant to every rigid motion, so they cannot tell the two fingers of a gripper apart
on a symmetric grasp, nor a grasp from above from one from the side):

* local ``side_radial``, ``side_left``, ``side_up``: the unit direction from h to p_i in the frame of
  :func:`~grasp_ik_ros.core.surface.egocentric_frame` (the horizontal direction from the base's z
  axis to h, left of it seen from above, up): which side of the grasp a contact is on, from the
  robot (missing when h is on the base's z axis or p_i at h);
* global ``elongation``, ``flatness``, ``fill``, ``axis_up``, ``edges``: the shape's second-moment
  descriptors and its sharp edges' length (:func:`~grasp_ik_ros.core.surface.shape_descriptors`; missing
  without a shape).

The planar sets keep :class:`ContourFeatures` (the shipped planar examples' numbers unchanged).

Cost: planar, one projection of the n contacts on the k contour edges and 2 n K contour
look-ups, vectorized; 60 us per contact set of the shipped example bag. On a mesh, one graph of
a few hundred surface samples per contact and scale (:class:`~grasp_ik_ros.core.surface.MeshPatches`),
so about 400 times the planar cost: ``python -m grasp_ik_ros.bench.surface_features`` printed, median
per contact set, 24 ms for 4 contacts (19 ms for 3) on a 2024-triangle sphere, 21 ms on a
1856-triangle cylinder, 13 ms on a 12-triangle box (2-core machine, load 2.2 from other jobs).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.geometry import ContourGeometry, hull_centre
from grasp_ik_ros.core.surface import (
    FLAT_RTOL,
    ContourPatches,
    MeshPatches,
    Patches,
    cross3,
    egocentric_frame,
    hull_centre_3d,
    shape_descriptors,
)
from grasp_ik_ros.errors import InvalidParameterError

__all__ = [
    'ContourFeatures',
    'FeatureSet',
    'FeatureValues',
    'SurfaceFeatures',
    'default_features',
    'evaluate',
]

#: A chord shorter than this (m) has no direction; the contour normal is used instead.
MIN_CHORD = 1e-12
#: A contact closer than this (m) to the hull centre has no direction to it.
MIN_DIRECTION = 1e-9
#: A vector area shorter than this (m^(d-1)) has no direction; the surface normal is used instead.
MIN_VECTOR_AREA = 1e-300


@dataclass(frozen=True)
class FeatureValues:
    """Features of one contact set.

    Attributes:
        local: ``(n, f_L)`` local features, one row per contact, in the contact set's order.
        global_: ``(f_G,)`` global features.
        local_mask: ``(f_L,)`` True where the local feature could be computed.
        global_mask: ``(f_G,)`` True where the global feature could be computed.
    """

    local: np.ndarray
    global_: np.ndarray
    local_mask: np.ndarray
    global_mask: np.ndarray


@runtime_checkable
class FeatureSet(Protocol):
    """What the example database needs from a feature set.

    Missing features are reported through :meth:`masks` (and named by :meth:`missing`); their
    values must be finite (0.0 by convention). A feature set may also offer
    ``compute(contacts) -> FeatureValues`` to compute everything in one pass; :func:`evaluate`
    uses it when present.
    """

    @property
    def local_names(self) -> tuple[str, ...]:
        """Names of the f_L local features."""
        ...

    @property
    def global_names(self) -> tuple[str, ...]:
        """Names of the f_G global features."""
        ...

    def local(self, contacts: ContactSet) -> np.ndarray:
        """``(n, f_L)`` local features, in the contact set's order."""
        ...

    def global_(self, contacts: ContactSet) -> np.ndarray:
        """``(f_G,)`` global features."""
        ...

    def masks(self, contacts: ContactSet) -> tuple[np.ndarray, np.ndarray]:
        """``(local_mask (f_L,), global_mask (f_G,))``: which features could be computed."""
        ...

    def missing(self, contacts: ContactSet) -> list[str]:
        """Names of the features that could not be computed."""
        ...


def evaluate(features: FeatureSet, contacts: ContactSet) -> FeatureValues:
    """Compute all features of a contact set with any :class:`FeatureSet`, checked.

    Args:
        features: the feature set.
        contacts: the contact set.

    Returns:
        The values and masks; a non-finite value is set to 0.0 and its feature masked out.

    Raises:
        InvalidParameterError: when the feature set returns arrays of the wrong shape.
    """
    compute = getattr(features, 'compute', None)
    if compute is not None:
        values = compute(contacts)
        local, glob, lmask, gmask = values.local, values.global_, values.local_mask, values.global_mask
    else:
        local = features.local(contacts)
        glob = features.global_(contacts)
        lmask, gmask = features.masks(contacts)
    f_l, f_g = len(features.local_names), len(features.global_names)
    local = np.asarray(local, dtype=float)
    glob = np.asarray(glob, dtype=float)
    lmask = np.asarray(lmask, dtype=bool)
    gmask = np.asarray(gmask, dtype=bool)
    if (local.shape != (contacts.n, f_l) or glob.shape != (f_g,) or lmask.shape != (f_l,)
            or gmask.shape != (f_g,)):
        raise InvalidParameterError(
            f'feature set {type(features).__name__} returned local {local.shape}, global {glob.shape}, '
            f'masks {lmask.shape}/{gmask.shape}; expected ({contacts.n}, {f_l}), ({f_g},), ({f_l},)/({f_g},)')
    bad_l = ~np.all(np.isfinite(local), axis=0)
    bad_g = ~np.isfinite(glob)
    if np.any(bad_l) or np.any(bad_g) or compute is None:
        local = np.where(np.isfinite(local) & lmask & ~bad_l, local, 0.0)
        glob = np.where(bad_g | ~gmask, 0.0, glob)
        lmask = lmask & ~bad_l
        gmask = gmask & ~bad_g
    return FeatureValues(local, glob, lmask, gmask)


@dataclass(frozen=True)
class ContourFeatures:
    """The default feature set: distances to the COM, multi-scale convexity on contours and meshes (module doc).

    Attributes:
        scales: the arc-length half-widths r_k (m) of the convexity and normal estimates.
    """

    scales: tuple[float, ...] = (0.01, 0.02, 0.04)

    def __post_init__(self) -> None:
        """Validate the scales.

        Raises:
            InvalidParameterError: unless every scale is finite and > 0.
        """
        try:
            scales = tuple(float(r) for r in self.scales)
        except (TypeError, ValueError):
            raise InvalidParameterError(
                f'scales must be a sequence of numbers, got {self.scales!r}') from None
        if not all(np.isfinite(r) and r > 0.0 for r in scales):
            raise InvalidParameterError(f'every scale must be finite and > 0 (metres), got {scales}')
        object.__setattr__(self, 'scales', scales)
        object.__setattr__(self, '_r', np.array(scales, dtype=float))
        object.__setattr__(self, '_offsets', np.concatenate((-self._r, self._r)))
        object.__setattr__(self, '_names', (('com_distance',) + tuple(f'convexity_r{r:g}' for r in scales),
                                            ('hull_com_distance',) + tuple(f'normal_angle_r{r:g}' for r in scales)))

    @property
    def local_names(self) -> tuple[str, ...]:
        """``('com_distance', 'convexity_r0.01', ...)``."""
        return self._names[0]

    @property
    def global_names(self) -> tuple[str, ...]:
        """``('hull_com_distance', 'normal_angle_r0.01', ...)``."""
        return self._names[1]

    def compute(self, contacts: ContactSet) -> FeatureValues:
        """All features and masks of a contact set in one pass (the formulas of the module docstring).

        Args:
            contacts: a validated contact set (any number of contacts >= 1).

        Returns:
            Local ``(n, 1 + K)``, global ``(1 + K,)`` and their masks.
        """
        if contacts.spatial:
            return self._spatial(contacts)
        p = contacts.points
        n = p.shape[0]
        k = self._r.shape[0]
        local = np.zeros((n, 1 + k))
        glob = np.zeros(1 + k)
        lmask = np.ones(1 + k, dtype=bool)
        gmask = np.ones(1 + k, dtype=bool)
        pc = p.view(np.complex128)
        h = hull_centre(p)
        if contacts.com is not None:
            com = complex(contacts.com[0], contacts.com[1])
            local[:, 0:1] = np.abs(pc - com)
            glob[0] = abs(complex(h[0], h[1]) - com)
        else:
            lmask[0] = gmask[0] = False
        if not k:
            return FeatureValues(local, glob, lmask, gmask)
        if contacts.contour is not None:
            normals = self._chord_normals(contacts.contour, p, local)
        else:
            lmask[1:] = False
            normals = contacts.normals.view(np.complex128)
        v = complex(h[0], h[1]) - pc
        ok = np.abs(v[:, 0]) > MIN_DIRECTION
        if ok.all():
            z = v * normals.conj()
            angles = np.arctan2(np.abs(z.imag), z.real)
        elif ok.any():
            z = v * normals.conj()
            angles = np.arctan2(np.abs(z.imag), z.real)[ok]
        else:
            gmask[1:] = False
            return FeatureValues(local, glob, lmask, gmask)
        glob[1:] = angles.sum(axis=0) / angles.shape[0]
        return FeatureValues(local, glob, lmask, gmask)

    def compute_general(self, contacts: ContactSet) -> FeatureValues:
        """All features by the general definition, evaluated literally (module docstring).

        The patches come from the contour (exact arc lengths) or from the shape (graph
        geodesics); a set with neither gets the features of the contacts alone. For a planar set
        this agrees with :meth:`compute` to rounding; :meth:`compute` uses it for spatial sets.
        """
        if contacts.spatial:
            return self._spatial(contacts)
        if contacts.contour is None:
            return self.compute(contacts)
        return self._on_surface(contacts, ContourPatches(contacts.contour), hull_centre(contacts.points))

    def _spatial(self, contacts: ContactSet) -> FeatureValues:
        """The features of a spatial contact set: on its shape, or from the contacts alone."""
        h = hull_centre_3d(contacts.points)
        if contacts.shape is not None:
            return self._on_surface(contacts, MeshPatches(contacts.shape), h)
        p = contacts.points
        n = p.shape[0]
        k = self._r.shape[0]
        local = np.zeros((n, 1 + k))
        glob = np.zeros(1 + k)
        lmask = np.zeros(1 + k, dtype=bool)
        gmask = np.ones(1 + k, dtype=bool)
        lmask[0] = gmask[0] = _com_distances(contacts, h, local, glob)
        v = h - p
        ok = np.linalg.norm(v, axis=1) > MIN_DIRECTION
        if k and ok.any():
            glob[1:] = float(_angles(contacts.normals[ok], v[ok]).mean())
        elif k:
            gmask[1:] = False
        return FeatureValues(local, glob, lmask, gmask)

    def _on_surface(self, contacts: ContactSet, patches_of, h: np.ndarray) -> FeatureValues:
        """The general definition with the patches from ``patches_of(points, scales) -> Patches``."""
        p = contacts.points
        n = p.shape[0]
        k = self._r.shape[0]
        local = np.zeros((n, 1 + k))
        glob = np.zeros(1 + k)
        lmask = np.ones(1 + k, dtype=bool)
        gmask = np.ones(1 + k, dtype=bool)
        lmask[0] = gmask[0] = _com_distances(contacts, h, local, glob)
        if not k:
            return FeatureValues(local, glob, lmask, gmask)
        patches: Patches = patches_of(p, self._r)
        normals = np.zeros((n, k, p.shape[1]))
        for i in range(n):
            for j in range(k):
                normals[i, j], centre = fitted_plane(patches.boundaries[i][j], patches.vector_areas[i, j],
                                                     patches.surface_normals[i])
                local[i, 1 + j] = float((patches.projected[i] - centre) @ normals[i, j]) / self._r[j]
        v = h - p
        ok = np.linalg.norm(v, axis=1) > MIN_DIRECTION
        if not ok.any():
            gmask[1:] = False
            return FeatureValues(local, glob, lmask, gmask)
        for j in range(k):
            glob[1 + j] = float(_angles(normals[ok, j], v[ok]).mean())
        return FeatureValues(local, glob, lmask, gmask)

    def _chord_normals(self, contour: np.ndarray, p: np.ndarray, local: np.ndarray) -> np.ndarray:
        geo = ContourGeometry(contour, validate=False)
        proj = geo.project(p)
        k = self._r.shape[0]
        ends = geo.point_complex(proj.arclength[:, None] + self._offsets)
        a = ends[:, :k]
        chord = ends[:, k:] - a
        clen = np.abs(chord)
        if clen.min() > MIN_CHORD:
            normals = -1j * chord / clen
        else:
            degenerate = clen <= MIN_CHORD
            contour_normals = geo.normal_at(proj.points).view(np.complex128)
            normals = np.where(degenerate, contour_normals, -1j * chord / np.where(degenerate, 1.0, clen))
        rel = proj.points.view(np.complex128) - a
        local[:, 1:] = (rel * normals.conj()).real / self._r
        return normals

    def local(self, contacts: ContactSet) -> np.ndarray:
        """``(n, 1 + K)`` local features (0.0 where missing)."""
        return self.compute(contacts).local

    def global_(self, contacts: ContactSet) -> np.ndarray:
        """``(1 + K,)`` global features (0.0 where missing)."""
        return self.compute(contacts).global_

    def masks(self, contacts: ContactSet) -> tuple[np.ndarray, np.ndarray]:
        """``(local_mask, global_mask)``: True where the feature could be computed."""
        values = self.compute(contacts)
        return values.local_mask, values.global_mask

    def missing(self, contacts: ContactSet) -> list[str]:
        """Names of the features that cannot be computed for this contact set."""
        lmask, gmask = self.masks(contacts)
        return ([name for name, ok in zip(self.local_names, lmask, strict=True) if not ok]
                + [name for name, ok in zip(self.global_names, gmask, strict=True) if not ok])


#: The local features :class:`SurfaceFeatures` adds: a contact's direction from the hull centre, seen from the robot.
SIDE_NAMES = ('side_radial', 'side_left', 'side_up')
#: The global features :class:`SurfaceFeatures` adds: the shape's second-moment descriptors.
SHAPE_NAMES = ('elongation', 'flatness', 'fill', 'axis_up', 'edges')


@dataclass(frozen=True)
class SurfaceFeatures(ContourFeatures):
    """The 3-D feature set: :class:`ContourFeatures` plus the contacts' sides seen from the robot and the shape's form.

    See the module docstring ("Spatial grasps"). A planar contact set gets the added features missing.
    """

    #: The global features that describe the object's form, not the grasp: the preference model's ``form``
    #: descriptors (:mod:`~grasp_ik_ros.core.preferences.descriptors`).
    form_names = SHAPE_NAMES
    #: The local features that say which side of the grasp a contact is on, seen from the robot.
    side_names = SIDE_NAMES

    @property
    def local_names(self) -> tuple[str, ...]:
        """:attr:`ContourFeatures.local_names` and :data:`SIDE_NAMES`."""
        return super().local_names + SIDE_NAMES

    @property
    def global_names(self) -> tuple[str, ...]:
        """:attr:`ContourFeatures.global_names` and :data:`SHAPE_NAMES`."""
        return super().global_names + SHAPE_NAMES

    def compute(self, contacts: ContactSet) -> FeatureValues:
        """:meth:`ContourFeatures.compute`, then the sides and the shape descriptors (module docstring)."""
        base = super().compute(contacts)
        n = contacts.n
        side = np.zeros((n, len(SIDE_NAMES)))
        side_mask = np.zeros(len(SIDE_NAMES), dtype=bool)
        form = np.zeros(len(SHAPE_NAMES))
        form_mask = np.zeros(len(SHAPE_NAMES), dtype=bool)
        if contacts.spatial:
            h = hull_centre_3d(contacts.points)
            frame = egocentric_frame(h)
            d = contacts.points - h
            length = np.linalg.norm(d, axis=1)
            if frame is not None and np.all(length > MIN_DIRECTION):
                side = (d / length[:, None]) @ frame.T
                side_mask[:] = True
            if contacts.shape is not None:
                form = shape_descriptors(contacts.shape)
                form_mask[:] = True
        return FeatureValues(np.hstack([base.local, side]), np.concatenate([base.global_, form]),
                             np.concatenate([base.local_mask, side_mask]),
                             np.concatenate([base.global_mask, form_mask]))

    def compute_general(self, contacts: ContactSet) -> FeatureValues:
        """:meth:`compute` (the added features have one definition)."""
        return self.compute(contacts)


def default_features(spatial: bool) -> ContourFeatures:
    """The default feature set: :class:`SurfaceFeatures` for 3-D contact sets, else :class:`ContourFeatures`."""
    return SurfaceFeatures() if spatial else ContourFeatures()


def fitted_plane(boundary: np.ndarray, vector_area: np.ndarray, surface_normal: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The least-squares plane (2-D: line) of a patch boundary: ``(outward unit normal (d,), centroid (d,))``.

    Oriented along the patch's vector area; when the boundary spans no plane (line) the normal is
    the vector area's direction, or ``surface_normal`` when that vanishes (module docstring).
    """
    d = surface_normal.shape[0]
    centre = boundary.mean(axis=0) if boundary.shape[0] else np.zeros(d)
    length = float(np.linalg.norm(vector_area))
    reference = vector_area / length if length > MIN_VECTOR_AREA else surface_normal
    normal = reference
    if boundary.shape[0] >= d:
        _, sv, vt = np.linalg.svd(boundary - centre, full_matrices=False)
        if sv[0] > MIN_CHORD and sv[d - 2] > FLAT_RTOL * sv[0]:
            normal = vt[d - 1]
    if float(normal @ reference) < 0.0:
        normal = -normal
    return normal, centre


def _com_distances(contacts: ContactSet, h: np.ndarray, local: np.ndarray, glob: np.ndarray) -> bool:
    """Write ``com_distance`` (``local[:, 0]``) and ``hull_com_distance`` (``glob[0]``); False without a COM."""
    if contacts.com is None:
        return False
    local[:, 0] = np.linalg.norm(contacts.points - contacts.com, axis=1)
    glob[0] = float(np.linalg.norm(h - contacts.com))
    return True


def _angles(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``atan2(|u x v|, u . v)`` row by row, for 2-D or 3-D vectors."""
    if u.shape[-1] == 2:
        cross = np.abs(u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0])
    else:
        cross = np.linalg.norm(cross3(u, v), axis=-1)
    return np.arctan2(cross, np.sum(u * v, axis=-1))
