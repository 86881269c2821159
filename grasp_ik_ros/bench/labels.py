"""What a reader of the tables and plots sees: method labels (the default marked) and metric names.

The metric names follow :mod:`grasp_ik_ros.evaluation.imitation`; the top joint's is read from
the run's robot facts (``results['data']['top_joint']``, the hierarchy's most relevant joint).
"""

from __future__ import annotations

from grasp_ik_ros.bench.methods import DEFAULT_MODE, DLS_EXAMPLE_ONLY, NEAREST_COPY, PAPER_CHOICE, PAPER_MODES


def label(name: str) -> str:
    """What a reader sees for a method: the default mode says it is the default."""
    if name == DEFAULT_MODE:
        return f'tree, {name} (default)'
    if name == PAPER_CHOICE:
        return f"tree, {name} (paper's choice)"
    if name in PAPER_MODES:
        return f'tree, {name} (paper)'
    if name == NEAREST_COPY:
        return 'nearest copy'
    if name == DLS_EXAMPLE_ONLY:
        return 'DLS, example seed'
    if name.startswith('dls_random'):
        return f'DLS, {name[len("dls_random"):].split("_")[0]} random seeds'
    if name.startswith('dls_example+random'):
        return f'DLS, example + {name[len("dls_example+random"):].split("_")[0]} random'
    return name


def top_joint(data: dict) -> str:
    """The hierarchy's most relevant joint, as it is written in the tables (``_`` as spaces)."""
    return str(data.get('top_joint') or 'top joint').replace('_', ' ')


def top_joint_error(data: dict, unit: bool = True) -> str:
    """``'<top joint> err.'``, with its unit when asked (``'abduction err. (rad)'``)."""
    text = f'{top_joint(data)} err.'
    return f'{text} ({data["top_joint_unit"]})' if unit and data.get('top_joint_unit') else text


#: Rates and distances of the imitation plots, with their legend labels.
IMITATION_METRICS = (('success_when_exists', 'success (valid exists)'), ('assignment_match', 'assignment match'),
                     ('posture_match', 'posture match'), ('joint_distance_median', 'joint distance (median)'))
