"""Grasp features (paper Sec. IV-A): what the example database compares.

The paper takes its features from earlier work; these are this package's definitions. Any
:class:`FeatureSet` can replace them (the paper asks only that features be fast and tell grasp
types apart). The default, :class:`ContourFeatures`, with scales r_1..r_K (default 0.01, 0.02,
0.04 m), gives f_L = 1 + K local features per contact and f_G = 1 + K global features per set.

Notation: contacts p_1..p_n (base frame, metres), the object's closed CCW contour C with
perimeter P, its centre of mass c (the area centroid of C, or the COM given with the contacts),
and gamma(s) the contour point at arc length s (CCW, modulo P). For the convexity, p_i is
replaced by its projection q_i onto C (the nearest contour point, at arc length s_i; q_i = p_i
when p_i lies on C, so a contact a little off the contour does not bias the measure); the
distances and angles use p_i as given.

Local features of contact i:

* ``com_distance``: ``l_0 = |p_i - c|``.
* ``convexity_r<r_k>``, k = 1..K: with the chord ends ``a = gamma(s_i - r_k)`` and
  ``b = gamma(s_i + r_k)`` and the chord's outward unit normal
  ``u_ik = perp(b - a) / |b - a|`` where ``perp(x, y) = (y, -x)`` (to the right of the CCW
  direction of travel, i.e. out of the object), ``l_k = ((q_i - a) . u_ik) / r_k``:
  positive where the contour bulges out, 0 on a straight edge, negative in a concavity. On a
  circle of radius R it is ``R (1 - cos(r_k / R)) / r_k ~ r_k / (2 R)``; at a right-angle
  corner ``+1/sqrt(2)``, at a right-angle inner corner ``-1/sqrt(2)``; always in [-1, 1].

Global features of the set, with the reference point h = the centre of the contacts' convex
hull (the area centroid of the hull polygon; for 3 contacts the triangle's centroid; when the
hull has no area, i.e. 1-2 contacts or collinear ones, the mean of the contacts):

* ``hull_com_distance``: ``g_0 = |h - c|``.
* ``normal_angle_r<r_k>``: ``g_k = (1 / |I|) sum_{i in I} angle(u_ik, h - p_i)``, the mean over
  the contacts of the angle in [0, pi] between the outward normal estimated at scale r_k (the
  chord normal u_ik above) and the line from p_i to h, computed as
  ``atan2(|u x v|, u . v)``; I holds the contacts with ``|h - p_i| > 1e-9`` m (a contact at h
  has no direction to it).

Missing data (never a silent substitute; a missing feature's value is 0.0 and its mask False):

* No contour: the convexity features are missing; the normal-angle features use the contact
  normals given with the contact set instead of the chord normals, so all K of them are equal.
* No centre of mass (no contour and no COM given): ``com_distance`` and ``hull_com_distance``
  are missing.
* No contact has a direction to h (e.g. a single contact): the normal-angle features are missing.

Spatial contact sets (3-D, no object shape yet): the same definitions with ``h`` the mean of the
contacts and the angles between the given normals and the lines to ``h`` (``atan2(|n x v|,
n . v)``); the convexities are missing.

Degenerate geometry does not divide by zero: a chord shorter than 1e-12 m (only possible when
2 r_k is a multiple of P) takes the contour's normal at p_i instead of the chord normal; the
scales are validated positive, so the division by r_k is safe. Values are always finite.

Cost: one projection of the n contacts on the k contour edges and 2 n K contour look-ups,
vectorized (complex arithmetic); about 0.1 ms for 3 contacts on a 128-vertex contour on the
project's 2-core machine.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.geometry import ContourGeometry, hull_centre
from grasp_ik_ros.errors import InvalidParameterError

__all__ = [
    'ContourFeatures',
    'FeatureSet',
    'FeatureValues',
    'evaluate',
]

#: A chord shorter than this (m) has no direction; the contour normal is used instead.
MIN_CHORD = 1e-12
#: A contact closer than this (m) to the hull centre has no direction to it.
MIN_DIRECTION = 1e-9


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
    """The default feature set: distances to the COM and multi-scale convexity (module docstring).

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

    @property
    def local_names(self) -> tuple[str, ...]:
        """``('com_distance', 'convexity_r0.01', ...)``."""
        return ('com_distance',) + tuple(f'convexity_r{r:g}' for r in self.scales)

    @property
    def global_names(self) -> tuple[str, ...]:
        """``('hull_com_distance', 'normal_angle_r0.01', ...)``."""
        return ('hull_com_distance',) + tuple(f'normal_angle_r{r:g}' for r in self.scales)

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

    def _spatial(self, contacts: ContactSet) -> FeatureValues:
        """The features of a spatial contact set from the contacts alone (no object shape).

        The same definitions in 3-D, with ``h`` the mean of the contacts and the given contact
        normals for the normal angles (``atan2(|n x v|, n . v)``); the convexities need a
        surface and are missing.
        """
        p = contacts.points
        n = p.shape[0]
        k = self._r.shape[0]
        local = np.zeros((n, 1 + k))
        glob = np.zeros(1 + k)
        lmask = np.zeros(1 + k, dtype=bool)
        gmask = np.ones(1 + k, dtype=bool)
        h = p.mean(axis=0)
        if contacts.com is not None:
            local[:, 0] = np.linalg.norm(p - contacts.com, axis=1)
            glob[0] = float(np.linalg.norm(h - contacts.com))
            lmask[0] = True
        else:
            gmask[0] = False
        v = h - p
        ok = np.linalg.norm(v, axis=1) > MIN_DIRECTION
        if k and ok.any():
            nv = contacts.normals[ok]
            angles = np.arctan2(np.linalg.norm(np.cross(nv, v[ok]), axis=1), np.sum(nv * v[ok], axis=1))
            glob[1:] = float(angles.mean())
        elif k:
            gmask[1:] = False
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
