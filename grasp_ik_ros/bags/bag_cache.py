"""A bag's examples as read before, from the package's disk cache: a process that loads the same bag again reads no bag.

Reading a bag is most of what a process does before its first answer, apart from the compiled
completion's load: importing rosbags and building its type store (~0.3 s), then decoding every
message and checking every shape (0.25 s for the Panda's 50 shipped examples, their meshes 20 000
points). :func:`load` keeps what one bag gave -- its examples, and the skipped, warning and note
lines -- in the package's cache (:mod:`grasp_ik_ros.cache`), keyed by a SHA-1 of

* the bag's files, name and content (any change of the bag, a recorded example appended, reads it again);
* how it is read: the path as given (the lines name it), the robot's joint names, finger count and
  whether it is spatial, the topics, the pairing tolerance, the base frame;
* the source of the code that reads and builds the examples (``bags/``, ``core/``, ``messages.py``,
  ``errors.py``): a new version reads the bag again.

A bag in which an assignment had to be derived by the robot's forward kinematics is not cached (the
result depends on the robot's kinematics, not only on what the key names). An entry holds the
pickled result, written by this package into the user's own cache folder (the trust of a ``.pyc``
file); one that cannot be read or does not unpickle is ignored and replaced. Reading errors are
never cached: a bag that fails is read (and fails) again.
"""

from __future__ import annotations

import hashlib
import pickle
from pathlib import Path

import numpy as np

from grasp_ik_ros import cache

__all__ = ['bag_digest', 'load']

#: The cache's name for these entries.
KIND = 'bag'
#: Bags kept (the most recently written); a node that records examples writes one a reload.
MAX_FILES = 32

_CODE_VERSION: str | None = None


def _code_version() -> str:
    """A digest of the source that turns a bag into examples."""
    global _CODE_VERSION
    if _CODE_VERSION is None:
        package = Path(__file__).resolve().parents[1]
        h = hashlib.sha1()
        files = [*sorted((package / 'bags').glob('*.py')), *sorted((package / 'core').rglob('*.py')),
                 package / 'messages.py', package / 'errors.py']
        for path in files:
            h.update(path.relative_to(package).as_posix().encode())
            h.update(path.read_bytes())
        _CODE_VERSION = h.hexdigest()
    return _CODE_VERSION


def bag_digest(bag: Path) -> str:
    """SHA-1 of a bag's files: a bag directory's regular files (names and contents), or a bare storage file."""
    h = hashlib.sha1()
    files = [bag] if bag.is_file() else sorted(p for p in bag.iterdir() if p.is_file())
    for path in files:
        h.update(path.name.encode() + b'\0')
        with open(path, 'rb') as handle:
            for block in iter(lambda: handle.read(1 << 20), b''):
                h.update(block)
        h.update(b'\0')
    return h.hexdigest()


def _key(loader) -> str:
    h = hashlib.sha1(_code_version().encode())
    h.update(bag_digest(loader.bag).encode())
    robot = loader.robot
    how = (str(loader.bag), str(loader.bag.absolute()), loader.joint_names, loader.n_fingers,
           bool(getattr(robot, 'spatial', False)), repr(loader.topics), loader.tol_ns, loader.base_frame)
    h.update(repr(how).encode())
    return h.hexdigest()


def load(loader) -> list:
    """``loader.load()`` (a :class:`~grasp_ik_ros.bags.reader._BagLoader`), from the cache when it holds this bag.

    On a hit the loader's ``skipped``, ``warnings`` and ``notes`` are those of the first read.
    """
    if cache.cache_dir() is None:
        return loader.load()
    try:
        name = _key(loader)
    except OSError:  # the bag cannot be read: the loader says why
        return loader.load()
    data = cache.load(KIND, name)
    if data is not None:
        try:
            examples, skipped, warnings, notes = pickle.loads(data['entry'].tobytes())
            loader.skipped.extend(skipped)
            loader.warnings.extend(warnings)
            loader.notes.extend(notes)
            return examples
        except Exception:  # noqa: BLE001 - not an entry of this version: the bag is read again (below)
            pass
    examples = loader.load()
    if not loader.derived:
        entry = pickle.dumps((examples, loader.skipped, loader.warnings, loader.notes),
                             protocol=pickle.HIGHEST_PROTOCOL)
        cache.store(KIND, name, MAX_FILES, entry=np.frombuffer(entry, dtype=np.uint8))
    return examples


def joint_names_and_shapes(bag: Path, read) -> tuple[tuple[str, ...], bool, str] | None:
    """``read(bag)``, from the cache when it holds this bag (the shipped bags are opened to find the robot's).

    ``read`` gives the joint names of a bag's first joint state, whether it has a shape topic and its first contact
    set's frame, or None.
    """
    if cache.cache_dir() is None:
        return read(bag)
    try:
        name = hashlib.sha1(f'{_code_version()} robot {bag_digest(bag)}'.encode()).hexdigest()
    except OSError:
        return read(bag)
    data = cache.load(KIND + '_robot', name)
    if data is not None and {'names', 'spatial', 'frame'} <= set(data):
        return tuple(str(n) for n in data['names']), bool(data['spatial']), str(data['frame'])
    found = read(bag)
    if found is not None:
        cache.store(KIND + '_robot', name, MAX_FILES, names=np.array(found[0], dtype=str),
                    spatial=np.array(found[1]), frame=np.array(found[2]))
    return found
