"""Pictures of grasps with matplotlib (``grasp-ik show``, ``make demo``, the README).

:func:`draw_grasp` draws one grasp into a matplotlib Axes: the object's contour (filled), the
palm plate, each finger's body from its base to its tip (one colour per finger), the arm links
faintly, the contacts with their outward normals as arrows and, on request, a small overview of
the whole arm in a corner. :func:`draw_examples` lays several examples out in a grid and writes the
picture. Nothing here needs a display: :func:`draw_examples` draws on a bare
:class:`matplotlib.figure.Figure` (the Agg canvas), so it neither needs nor changes pyplot's
backend. Like every core module this imports no ROS; matplotlib is imported when first used.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.robots.scara.model import RobotModel

#: Colour of each finger, in finger order (thumb first).
FINGER_COLOURS = ('tab:red', 'tab:blue', 'tab:green', 'tab:purple', 'tab:brown', 'tab:olive')
#: Length (m) of a drawn outward normal.
NORMAL_LENGTH = 0.018


def use_agg() -> None:
    """Select matplotlib's non-interactive Agg backend (for scripts that use pyplot)."""
    import matplotlib

    matplotlib.use('Agg')


def posture(q, robot: RobotModel) -> str:
    """``'elbow up'`` (elbow joint < 0) or ``'elbow down'``."""
    return 'elbow up' if float(np.asarray(q, dtype=float)[robot.index(robot.arm_joint_names[1])]) < 0 else 'elbow down'


def describe(q, robot: RobotModel) -> str:
    """Short text: abduction and posture, e.g. ``'abduction 0.32 rad, elbow up'``."""
    q = np.asarray(q, dtype=float)
    return f'abduction {q[robot.index(robot.abduction_joint)]:.2f} rad, {posture(q, robot)}'


def _holder(robot: RobotModel, tips: np.ndarray, contacts: ContactSet, assignment) -> list[int | None]:
    """For each contact, the finger holding it (from the assignment, else the nearest tip within 1 mm)."""
    holder: list[int | None] = [None] * contacts.n
    if assignment is not None and len(assignment) == robot.n_fingers:
        for finger, c in enumerate(assignment):
            if 0 <= int(c) < contacts.n:
                holder[int(c)] = finger
        return holder
    d = np.linalg.norm(contacts.points[:, None, :] - tips[None, :, :], axis=2)
    for j in range(contacts.n):
        i = int(np.argmin(d[j]))
        if d[j, i] < 1e-3:
            holder[j] = i
    return holder


def draw_grasp(ax, robot: RobotModel, q, contacts: ContactSet | None = None, title: str = '',
               assignment=None, show_arm: bool = True, zoom: bool = True, overview: bool = False,
               legend: bool = False) -> None:
    """Draw one grasp: object, palm plate, finger bodies, arm links, contacts and normals.

    Args:
        ax: a matplotlib Axes.
        robot: the robot model.
        q: joint vector (``robot.joint_names`` order).
        contacts: the contact set; its contour is drawn when known, each contact with its index
            (``c<j>``, coloured by the finger that holds it) and its outward normal as an arrow.
        title: the axes title.
        assignment: ``assignment[i]`` = contact held by finger i; default: the finger whose tip
            is at the contact.
        show_arm: draw the arm links (faintly).
        zoom: frame the hand and the object (the arm then leaves the frame) rather than the arm.
        overview: with ``zoom``, add a small picture of the whole arm and the object in a corner.
        legend: add a legend of the fingers.
    """
    q = np.asarray(q, dtype=float)
    k = robot.fk(q)
    tips, bases = k.tips, k.bases
    x, y, phi = (float(v) for v in k.palm)
    c, s = np.cos(phi), np.sin(phi)
    w = robot.palm_half_width
    plate = np.array([[x + w * s, y - w * c], [x - w * s, y + w * c]])
    arm = np.array([[0.0, 0.0], k.elbow_point, k.wrist_point, [x, y]])
    contour = contacts.contour if contacts is not None else None
    if contour is not None:
        poly = np.vstack([contour, contour[:1]])
        ax.fill(poly[:, 0], poly[:, 1], color='0.86', zorder=1)
        ax.plot(poly[:, 0], poly[:, 1], color='0.3', lw=1.0, zorder=2)
    if show_arm:
        ax.plot(arm[:, 0], arm[:, 1], '-', color='0.55', lw=5, alpha=0.35, solid_capstyle='round', zorder=3)
        ax.plot(arm[:3, 0], arm[:3, 1], 'o', color='0.45', ms=5, alpha=0.5, zorder=3)
    ax.plot(plate[:, 0], plate[:, 1], color='0.15', lw=4.5, solid_capstyle='butt', zorder=4)
    for i, f in enumerate(robot.fingers):
        col = FINGER_COLOURS[i % len(FINGER_COLOURS)]
        # the knuckle: from the palm plate straight out to the finger base
        foot = np.array([x, y]) + np.dot(bases[i] - [x, y], [-s, c]) * np.array([-s, c])
        ax.plot([foot[0], bases[i][0]], [foot[1], bases[i][1]], color='0.6', lw=1.0, ls='--', zorder=4)
        ax.plot([bases[i][0], tips[i][0]], [bases[i][1], tips[i][1]], color=col, lw=3, zorder=5,
                solid_capstyle='round', label=f.name + (' (thumb)' if i == 0 else ''))
        ax.plot(*bases[i], 's', color=col, ms=4.5, zorder=5)
    if contacts is not None:
        p, n = contacts.points, contacts.normals
        holder = _holder(robot, tips, contacts, assignment)
        ax.quiver(p[:, 0], p[:, 1], n[:, 0] * NORMAL_LENGTH, n[:, 1] * NORMAL_LENGTH, angles='xy',
                  scale_units='xy', scale=1.0, width=0.006, headwidth=4, color='k', zorder=7)
        for j, pt in enumerate(p):
            col = FINGER_COLOURS[holder[j] % len(FINGER_COLOURS)] if holder[j] is not None else 'k'
            ax.plot(*pt, 'o', mfc='white', mec=col, mew=1.8, ms=6, zorder=8)
            off = -n[j] * 0.011
            ax.text(pt[0] + off[0], pt[1] + off[1], f'c{j}', fontsize=7, color=col, ha='center', va='center',
                    zorder=9, fontweight='bold')
    ax.set_aspect('equal')
    if zoom:
        pts = [plate, bases, tips]
        if contour is not None:
            pts.append(contour)
        if contacts is not None:
            pts.append(contacts.points)
        allp = np.vstack(pts)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        centre = 0.5 * (lo + hi)
        half = 0.5 * float(np.max(hi - lo)) + 0.02
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        if overview and show_arm:
            content = [allp] + [np.linspace(plate[0], plate[1], 15)] + \
                [np.linspace(bases[i], tips[i], 8) for i in range(robot.n_fingers)]
            _overview(ax, robot, arm, contour if contour is not None else tips, centre, half, np.vstack(content))
    ax.set_title(title, fontsize=8)
    ax.tick_params(labelsize=6)
    ax.set_xlabel('x (m)', fontsize=6, labelpad=1)
    ax.set_ylabel('y (m)', fontsize=6, labelpad=1)
    if legend:
        ax.legend(fontsize=6, loc='lower left', framealpha=0.8)


def _overview(ax, robot: RobotModel, arm: np.ndarray, shape: np.ndarray, centre, half, content: np.ndarray) -> None:
    """A small picture of the whole arm in the corner of ``ax`` that hides the fewest drawn points."""
    rel = (np.asarray(content) - (np.asarray(centre) - half)) / (2.0 * half)  # axes fraction
    size = 0.3
    corners = [(0.01, 0.01), (0.69, 0.01), (0.01, 0.69), (0.69, 0.69)]

    def hidden(corner):
        x0, y0 = corner
        inside = (rel[:, 0] >= x0 - 0.03) & (rel[:, 0] <= x0 + size + 0.03) & \
            (rel[:, 1] >= y0 - 0.03) & (rel[:, 1] <= y0 + size + 0.03)
        return int(inside.sum())

    corner = min(corners, key=hidden)
    ins = ax.inset_axes([corner[0], corner[1], size, size])
    reach = sum(robot.link_lengths) + robot.palm_offset + 0.1
    ins.add_patch(_circle(reach - 0.1))
    ins.plot(arm[:, 0], arm[:, 1], '-o', color='0.35', lw=1.5, ms=2)
    poly = np.vstack([shape, shape[:1]])
    ins.fill(poly[:, 0], poly[:, 1], color='0.5')
    ins.plot([centre[0] - half, centre[0] + half, centre[0] + half, centre[0] - half, centre[0] - half],
             [centre[1] - half, centre[1] - half, centre[1] + half, centre[1] + half, centre[1] - half],
             color='tab:orange', lw=0.8)
    ins.set_xlim(-reach, reach)
    ins.set_ylim(-reach, reach)
    ins.set_aspect('equal')
    ins.set_xticks([])
    ins.set_yticks([])
    ins.patch.set_alpha(0.85)


def _circle(radius: float):
    from matplotlib.patches import Circle

    return Circle((0.0, 0.0), radius, fill=False, ls=':', lw=0.6, color='0.5')


def example_title(example, robot: RobotModel) -> str:
    """Two-line title of an example: id and class, grasp type, abduction and posture."""
    q = example.joint_vector(robot.joint_names)
    src = example.source
    kind = example.extra.get('grasp_type') if isinstance(example.extra, dict) else None
    first = f'{src.object_class or "?"}' + (f' - {kind}' if kind else '')
    return f'{first}\n{describe(q, robot)}\n{src.id}'


def draw_example(ax, robot: RobotModel, example, title: str | None = None, **kwargs) -> None:
    """Draw one :class:`~grasp_ik_ros.core.example.Example` (see :func:`draw_grasp` for ``kwargs``)."""
    q = example.joint_vector(robot.joint_names)
    draw_grasp(ax, robot, q, example.contacts, example_title(example, robot) if title is None else title,
               example.assignment, **kwargs)


def draw_examples(examples, robot: RobotModel, out, columns: int = 3, titles=None, dpi: int = 110,
                  suptitle: str | None = None) -> Path:
    """Draw examples in a grid and write the picture.

    Args:
        examples: the examples (or anything with ``contacts``, ``assignment``, ``joint_vector``,
            ``source``, ``extra``).
        robot: the robot model.
        out: the picture's path; its suffix picks the format (``.png`` ...).
        columns: pictures per row.
        titles: one title per example; default :func:`example_title`.
        dpi: resolution.
        suptitle: a title for the whole picture.

    Returns:
        The path written.
    """
    from matplotlib.figure import Figure

    examples = list(examples)
    n = max(1, len(examples))
    cols = max(1, min(int(columns), n))
    rows = (n + cols - 1) // cols
    fig = Figure(figsize=(3.6 * cols, 3.9 * rows + (0.3 if suptitle else 0.0)))
    axes = fig.subplots(rows, cols, squeeze=False)
    for i, ax in enumerate(axes.flat):
        if i >= len(examples):
            ax.axis('off')
            continue
        draw_example(ax, robot, examples[i], titles[i] if titles else None, legend=(i == 0))
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout()
    path = Path(out)
    fig.savefig(path, dpi=dpi)
    return path
