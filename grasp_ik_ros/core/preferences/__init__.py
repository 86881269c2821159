"""What the demonstrator prefers: a model of the tree's discrete choices, learnt from the examples.

:class:`PreferenceModel` (fitted on an example database) gives a query's :class:`Preferences`: a
probability for each posture class and each finger assignment. The imitate search uses them in
its leaf cost and in the order it visits the assignments (:mod:`grasp_ik_ros.core.solver`).
"""

from grasp_ik_ros.core.preferences.descriptors import GROUPS, describe, side_patterns
from grasp_ik_ros.core.preferences.model import PreferenceModel, Preferences

__all__ = ['GROUPS', 'PreferenceModel', 'Preferences', 'describe', 'side_patterns']
