"""Pictures of 3-D grasps with matplotlib's 3-D axes (``grasp-ik show`` for a spatial robot, the README).

:func:`draw_grasp_3d` draws one grasp: the object's mesh (grey, translucent), the arm (light grey)
and each finger (one colour per finger, thumb first) as the segments of
:meth:`~grasp_ik_ros.core.robot.Robot.skeleton`, the contacts (black dots) and their outward
normals (arrows), each finger named in a legend, axes in metres. Two views per grasp: the whole robot from its base
with the object, and beside it the hand enlarged (the object, the fingers and the arm's last link).
:func:`draw_examples_3d` lays grasps out in a grid (one grasp 1100 px wide) and writes the picture on a bare
:class:`matplotlib.figure.Figure` (no display, pyplot's backend untouched).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from grasp_ik_ros.sim.plotting import FINGER_COLOURS

#: Length (m) of a drawn outward normal.
NORMAL_LENGTH = 0.03
#: Half the side (m) of the drawn cube around the contacts (at least).
VIEW_HALF = 0.09


def _segments(ax, robot, q, close: bool) -> np.ndarray:
    """Draw the skeleton (close: the fingers and the arm's last link only); return the points drawn."""
    drawn = []
    for k, (name, chain) in enumerate(robot.skeleton(q)):
        if name == 'arm' and close:
            chain = chain[-2:]
        colour = '0.55' if name == 'arm' else FINGER_COLOURS[(k - 1) % len(FINGER_COLOURS)]
        ax.plot(chain[:, 0], chain[:, 1], chain[:, 2], '-o', color=colour, lw=1.2 if name == 'arm' else 2.0,
                ms=2.0 if close else 1.0, label=None if name == 'arm' else name)
        drawn.append(chain)
    return np.vstack(drawn)


def _limits(ax, content: np.ndarray, minimum_half: float, floor: float | None = None) -> None:
    """Equal-aspect limits around ``content``; axes labelled in metres."""
    centre = 0.5 * (content.min(axis=0) + content.max(axis=0))
    half = max(minimum_half, 0.55 * float(np.max(np.ptp(content, axis=0))))
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    low = centre[2] - half if floor is None else min(floor, centre[2] - half)
    ax.set_zlim(low, low + 2 * half)
    ax.set_box_aspect((1, 1, 1))
    for label, setter in (('x (m)', ax.set_xlabel), ('y (m)', ax.set_ylabel), ('z (m)', ax.set_zlabel)):
        setter(label, fontsize=8, labelpad=2)
    ax.tick_params(labelsize=7, pad=0)


def _shape(ax, shape, alpha: float) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    ax.add_collection3d(Poly3DCollection(shape.vertices[shape.faces], facecolor='0.75', edgecolor='0.55',
                                         linewidth=0.2, alpha=alpha))


def draw_grasp_3d(ax, robot, q, contacts=None, title: str = '', whole=None) -> None:
    """Draw one grasp: the hand enlarged in ``ax``, the whole robot in ``whole`` (see the module docstring).

    Args:
        ax: a matplotlib Axes with ``projection='3d'``: the hand, the object and the contacts, enlarged.
        robot: the spatial robot.
        q: (m,) joint vector.
        contacts: the contact set (its ``shape`` drawn when present), or None.
        title: the title (of the whole-robot view when there is one, else of ``ax``).
        whole: an optional second 3-D Axes: the whole robot from its base, with the object.
    """
    q = np.asarray(q, dtype=float)
    shape = getattr(contacts, 'shape', None) if contacts is not None else None
    if shape is not None:
        _shape(ax, shape, 0.45)
    drawn = _segments(ax, robot, q, True)
    if contacts is not None:
        p, n = contacts.points, contacts.normals
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], color='k', s=14, depthshade=False, label='contacts')
        ax.quiver(p[:, 0], p[:, 1], p[:, 2], n[:, 0], n[:, 1], n[:, 2], length=NORMAL_LENGTH, color='k',
                  linewidth=1.0, arrow_length_ratio=0.3)
    _limits(ax, drawn if shape is None else np.vstack([drawn, shape.vertices]), VIEW_HALF)
    ax.legend(loc='upper left', fontsize=8, frameon=False)
    if whole is None:
        if title:
            ax.set_title(title, fontsize=9)
        return
    ax.set_title('the hand, enlarged', fontsize=9)
    everything = _segments(whole, robot, q, False)
    if shape is not None:
        _shape(whole, shape, 0.7)
        everything = np.vstack([everything, shape.vertices])
    _limits(whole, np.vstack([everything, np.zeros((1, 3))]), 0.2, floor=0.0)
    if title:
        whole.set_title(title, fontsize=9)


def example_title_3d(example) -> str:
    """``<object>: <grasp type>, <approach>`` and the arm posture below (what the bag's info says)."""
    extra = example.extra or {}
    parts = [str(extra[k]) for k in ('grasp_type', 'approach') if extra.get(k)]
    name = example.source.object_name or example.source.id
    title = f'{name}: {", ".join(parts)}' if parts else name
    return f'{title}\n{extra["arm_posture"]}' if extra.get('arm_posture') else title


def draw_examples_3d(examples, robot, out, columns: int = 2, titles=None, dpi: int = 110,
                     inches: tuple[float, float] = (5.0, 5.0)) -> Path:
    """Draw examples (each: the whole robot and its hand enlarged beside it) in a grid; write the picture.

    At the defaults one grasp is 1100 px wide (two 5-inch views at 110 dpi), a row of two 2200 px.

    Returns:
        The path written.
    """
    from matplotlib.figure import Figure

    examples = list(examples)
    cols = max(1, min(columns, len(examples)))
    rows = -(-len(examples) // cols)
    fig = Figure(figsize=(2 * inches[0] * cols, inches[1] * rows))
    for i, ex in enumerate(examples):
        whole = fig.add_subplot(rows, 2 * cols, 2 * i + 1, projection='3d')
        hand = fig.add_subplot(rows, 2 * cols, 2 * i + 2, projection='3d')
        title = titles[i] if titles is not None else example_title_3d(ex)
        draw_grasp_3d(hand, robot, ex.joint_vector(robot.joint_names), ex.contacts, title, whole)
        hand.view_init(elev=25, azim=-60)
        whole.view_init(elev=20, azim=-60)
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.04, top=0.93, wspace=0.08, hspace=0.15)
    fig.savefig(out, dpi=dpi)
    return Path(out)
