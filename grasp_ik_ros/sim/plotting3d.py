"""Pictures of 3-D grasps with matplotlib's 3-D axes (``grasp-ik show`` for a spatial robot, the README).

:func:`draw_grasp_3d` draws one grasp: the object's mesh (grey, translucent), the arm (light grey)
and each finger (one colour per finger, thumb first) as the segments of
:meth:`~grasp_ik_ros.core.robot.Robot.skeleton`, the contacts (black dots) and their outward
normals (arrows). The view holds the object, the fingers and the arm's last link, so the hand fills the drawing;
a small inset (lower left) shows the whole arm. :func:`draw_examples_3d` lays examples out in a grid and writes the
picture on a bare :class:`matplotlib.figure.Figure` (no display, pyplot's backend untouched).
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


def draw_grasp_3d(ax, robot, q, contacts=None, title: str = '', inset=None) -> None:
    """Draw one grasp into a 3-D Axes (see the module docstring).

    Args:
        ax: a matplotlib Axes with ``projection='3d'``.
        robot: the spatial robot.
        q: (m,) joint vector.
        contacts: the contact set (its ``shape`` drawn when present), or None.
        title: the Axes title.
        inset: an optional second 3-D Axes for the whole-arm view.
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    q = np.asarray(q, dtype=float)
    tips = robot.fingertips(q).points
    centre = tips.mean(axis=0)
    shape = getattr(contacts, 'shape', None) if contacts is not None else None
    if shape is not None:
        ax.add_collection3d(Poly3DCollection(shape.vertices[shape.faces], facecolor='0.75', edgecolor='0.55',
                                             linewidth=0.2, alpha=0.45))
    drawn = _segments(ax, robot, q, True)
    if contacts is not None:
        p, n = contacts.points, contacts.normals
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], color='k', s=10, depthshade=False)
        ax.quiver(p[:, 0], p[:, 1], p[:, 2], n[:, 0], n[:, 1], n[:, 2], length=NORMAL_LENGTH, color='k',
                  linewidth=1.0, arrow_length_ratio=0.3)
    content = drawn if shape is None else np.vstack([drawn, shape.vertices])
    centre = 0.5 * (content.min(axis=0) + content.max(axis=0))
    half = max(VIEW_HALF, 0.55 * float(np.max(np.ptp(content, axis=0))))
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel('x', labelpad=-12)
    ax.set_ylabel('y', labelpad=-12)
    ax.set_zlabel('z', labelpad=-12)
    ax.tick_params(labelsize=5, pad=-3)
    if title:
        ax.set_title(title, fontsize=7)
    if inset is not None:
        _segments(inset, robot, q, False)
        if shape is not None:
            inset.add_collection3d(Poly3DCollection(shape.vertices[shape.faces], facecolor='0.6', alpha=0.6))
        reach = max(float(np.max(np.abs(tips))), 0.3)
        inset.set_xlim(-reach, reach)
        inset.set_ylim(-reach, reach)
        inset.set_zlim(0.0, 2 * reach)
        inset.set_box_aspect((1, 1, 1))
        inset.set_axis_off()


def example_title_3d(example) -> str:
    """``<object>: <grasp type>, <approach>`` and the arm posture below (what the bag's info says)."""
    extra = example.extra or {}
    parts = [str(extra[k]) for k in ('grasp_type', 'approach') if extra.get(k)]
    name = example.source.object_name or example.source.id
    title = f'{name}: {", ".join(parts)}' if parts else name
    return f'{title}\n{extra["arm_posture"]}' if extra.get('arm_posture') else title


def draw_examples_3d(examples, robot, out, columns: int = 3, titles=None, dpi: int = 110,
                     inches: tuple[float, float] = (3.6, 3.9)) -> Path:
    """Draw examples in a grid of 3-D views and write the picture (format from the suffix).

    Returns:
        The path written.
    """
    from matplotlib.figure import Figure

    examples = list(examples)
    cols = max(1, min(columns, len(examples)))
    rows = -(-len(examples) // cols)
    fig = Figure(figsize=(inches[0] * cols, inches[1] * rows))
    for i, ex in enumerate(examples):
        ax = fig.add_subplot(rows, cols, i + 1, projection='3d')
        left, bottom = (i % cols) / cols, 1.0 - (i // cols + 1) / rows
        inset = fig.add_axes((left + 0.0 / cols, bottom + 0.02 / rows, 0.28 / cols, 0.28 / rows), projection='3d')
        title = titles[i] if titles is not None else example_title_3d(ex)
        draw_grasp_3d(ax, robot, ex.joint_vector(robot.joint_names), ex.contacts, title, inset)
        ax.view_init(elev=25, azim=-60 + 0 * i)
        inset.view_init(elev=20, azim=-60)
    fig.savefig(out, dpi=dpi)
    return Path(out)
