"""The info message of an example (``std_msgs/String``, JSON): provenance and float64 copies.

The object is ``{"id", "object_name", "object_class", "extra", "exact"}``; ``"exact"`` holds
float64 copies of what the standard messages carry with rounding (``"normals"`` -- a quaternion;
``"contour"`` -- Point32 is float32; ``"com"`` -- no standard field). A reader uses each copy only
when it agrees with the standard message, so that our own bags round-trip bit for bit while an
edited or foreign standard message always wins.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.example import Example
from grasp_ik_ros.errors import GraspIKError

#: Largest angle (rad) between an exact normal and the PoseArray's for the copy to be used.
NORMAL_AGREEMENT = 1e-6


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (tuple, set, frozenset)):
        return list(value)
    raise TypeError(f'{type(value).__name__} is not JSON-serializable')


def _json_extra(extra: dict) -> dict:
    """The JSON-serializable entries of ``extra`` (others are left out)."""
    out = {}
    for key, value in (extra or {}).items():
        try:
            text = json.dumps(value, default=_json_default, allow_nan=False)
        except (TypeError, ValueError):
            continue
        out[str(key)] = json.loads(text)
    return out


def encode_info(example: Example) -> str:
    """The info JSON of an example."""
    contacts = example.contacts
    exact: dict = {'normals': contacts.normals.tolist()}
    if contacts.contour is not None:
        exact['contour'] = contacts.contour.tolist()
    if contacts.com is not None:
        exact['com'] = [float(v) for v in contacts.com]
    info = {'id': example.source.id, 'object_name': str(example.source.object_name),
            'object_class': str(example.source.object_class), 'exact': exact}
    extra = _json_extra(example.extra)
    if extra:
        info['extra'] = extra
    return json.dumps(info, separators=(',', ':'), allow_nan=False)


def decode_info(msg) -> dict:
    """The info object of a ``String`` message.

    Raises:
        ValueError: not JSON, not an object, or a field of the wrong type.
    """
    try:
        info = json.loads(msg.data)
    except ValueError as exc:
        raise ValueError(f'not JSON: {exc}') from None
    if not isinstance(info, dict):
        raise ValueError('the JSON is not an object')
    for key in ('id', 'object_name', 'object_class'):
        if key in info and not isinstance(info[key], str):
            raise ValueError(f'"{key}" must be a string, got {info[key]!r}')
    for key in ('exact', 'extra'):
        if key in info and not isinstance(info[key], dict):
            raise ValueError(f'"{key}" must be an object')
    return info


def _exact_array(value, width: int) -> np.ndarray | None:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    if arr.ndim != 2 or arr.shape[1] != width or not np.all(np.isfinite(arr)):
        return None
    return arr


def apply_exact(contacts: ContactSet, exact: dict | None, contour_msg) -> tuple[ContactSet, bool]:
    """Use the info message's float64 copies where they agree with the standard messages.

    Args:
        contacts: the contact set as read from the standard messages.
        exact: the info's ``"exact"`` object, or None.
        contour_msg: the contour (k, >= 2) as read from the PolygonStamped, or None.

    Returns:
        (the contact set with the agreeing copies, whether every copy agreed).
    """
    if not exact:
        return contacts, True
    changes = {}
    agreed = True
    dim = contacts.points.shape[1]
    normals = _exact_array(exact.get('normals'), dim)
    if normals is not None and normals.shape == contacts.normals.shape:
        lengths = np.linalg.norm(normals, axis=1)
        unit = normals / np.where(lengths > 0, lengths, 1.0)[:, None]
        if dim == 2:
            cross = np.abs(unit[:, 0] * contacts.normals[:, 1] - unit[:, 1] * contacts.normals[:, 0])
        else:
            cross = np.linalg.norm(np.cross(unit, contacts.normals), axis=1)
        dot = np.sum(unit * contacts.normals, axis=1)
        if np.all(lengths > 0) and np.all(np.abs(np.arctan2(cross, dot)) <= NORMAL_AGREEMENT):
            changes['normals'] = np.ascontiguousarray(normals)
        else:
            agreed = False
    elif 'normals' in exact:
        agreed = False
    contour_ok = 'contour' not in exact
    if 'contour' in exact:
        poly = _exact_array(exact.get('contour'), 2)
        if poly is not None and contacts.contour is not None and contour_msg is not None:
            msg_xy = np.asarray(contour_msg, dtype=float)[:, :2]
            if poly.shape == msg_xy.shape and np.all(np.abs(poly - msg_xy) <= 1e-6 + 1e-6 * np.abs(poly)):
                try:
                    checked = ContactSet.create(contacts.points, contacts.normals, contour=poly)
                except GraspIKError:
                    checked = None
                if checked is not None:
                    changes['contour'] = checked.contour
                    changes['com'] = checked.com
                    contour_ok = True
        if not contour_ok:
            agreed = False
    if 'com' in exact and contour_ok:
        com = np.asarray(exact.get('com'), dtype=float).reshape(-1)
        if com.shape == (dim,) and np.all(np.isfinite(com)):
            changes['com'] = com
        else:
            agreed = False
    return (replace(contacts, **changes) if changes else contacts), agreed
