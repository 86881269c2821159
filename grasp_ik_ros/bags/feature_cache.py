"""The example database's features, cached on disk: a process that loads the same examples again skips them.

Every process that loads an examples bag (the CLI, each ``--workers`` process or Ray actor, the
node) computes the paper's features of every example (:class:`~grasp_ik_ros.core.database.ExampleDatabase`);
for 3-D examples with shapes that is most of the start-up (measured: 0.65 s for the Panda's 50 shipped
examples, 2.4 s for the UR5 + Allegro's 100). :func:`database` keeps them in one ``.npz`` file per
distinct set of examples in the package's cache (:mod:`grasp_ik_ros.cache`), keyed by a SHA-1 of
everything they are computed from -- each example's contacts (points, normals, contour, centre of
mass, shape) and assignment, the feature set, and the source of the core package (a new version
computes them again). A database built from the cache is the same, array for array, as one
computed afresh.

The cache is an optimisation only: an unreadable, corrupt or mismatched file is ignored (and
replaced). ``GRASP_IK_CACHE_DIR`` sets the folder; an empty value turns the cache off. The
:data:`MAX_FILES` most recently written example sets are kept.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from grasp_ik_ros import cache
from grasp_ik_ros.core import features as features_module
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.features import default_features

__all__ = ['database', 'key']

#: Databases of fewer examples are not cached (their features cost less than the file).
MIN_EXAMPLES = 2
#: The cache keeps the files of this many example sets, the most recently written (a node that records examples
#: writes one a reload).
MAX_FILES = 32
#: The cache's name for these entries.
KIND = 'features'

_CODE_VERSION: str | None = None


def _code_version() -> str:
    """A digest of the core package's source (the features' definition and everything it uses)."""
    global _CODE_VERSION
    if _CODE_VERSION is None:
        h = hashlib.sha1()
        core = Path(features_module.__file__).parent
        for path in sorted(core.rglob('*.py')):
            h.update(path.relative_to(core).as_posix().encode())
            h.update(path.read_bytes())
        _CODE_VERSION = h.hexdigest()
    return _CODE_VERSION


def _update(h, value) -> None:
    if value is None:
        h.update(b'-')
        return
    a = np.ascontiguousarray(np.asarray(value, dtype=float))
    h.update(repr(a.shape).encode())
    h.update(a.tobytes())


def key(examples, feature_set) -> str:
    """The cache key of a database of ``examples`` with ``feature_set`` (module docstring)."""
    h = hashlib.sha1(_code_version().encode())
    h.update(repr(feature_set).encode())
    for ex in examples:
        c = ex.contacts
        for value in (c.points, c.normals, c.contour, c.com):
            _update(h, value)
        if c.shape is None:
            h.update(b'no shape')
        else:
            _update(h, c.shape.vertices)
            _update(h, c.shape.faces)
        h.update(repr(tuple(int(i) for i in ex.assignment)).encode())
    return h.hexdigest()


def database(examples, joint_names=None, features=None) -> ExampleDatabase:
    """:class:`ExampleDatabase` of ``examples``, its features from the cache when it holds them (else computed, stored).

    Raises what the :class:`ExampleDatabase` constructor raises (the examples are checked as there).
    """
    examples = list(examples)
    if cache.cache_dir() is None or len(examples) < MIN_EXAMPLES:
        return ExampleDatabase(examples, features, joint_names)
    feature_set = features if features is not None else default_features(examples[0].contacts.spatial)
    name = key(examples, feature_set)
    data = cache.load(KIND, name)
    if data is not None:
        try:
            return ExampleDatabase.from_features(examples, data['local'], data['global_'], data['local_mask'],
                                                 data['global_mask'], features=feature_set, joint_names=joint_names)
        except Exception:  # noqa: BLE001 - a file that does not fit these examples: computed again (below)
            pass
    db = ExampleDatabase(examples, feature_set, joint_names)
    cache.store(KIND, name, MAX_FILES, local=db.local, global_=db.global_, local_mask=db.local_mask,
                global_mask=db.global_mask)
    return db
