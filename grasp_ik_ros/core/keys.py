"""Keys of the documents a user writes (contacts JSON, shapes, hand descriptions): none silently ignored.

:func:`key_problem` gives the sentence for the first key of a mapping that is not valid at its
place: its path (``shape.pose``), that it belongs elsewhere when it is a key of another level
(``"pose" belongs inside "box"``), a close spelling when there is one, and the valid keys there.
Each reader raises it as its own error class.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping

__all__ = ['key_path', 'key_problem']


def key_path(path: str, key) -> str:
    """``path.key`` (``key`` alone at the top level, ``path``: '')."""
    return f'{path}.{key}' if path else str(key)


def key_problem(data: Mapping, valid: Iterable[str], path: str = '', elsewhere: Mapping[str, str] | None = None,
                what: str = '') -> str | None:
    """The sentence for the first key of ``data`` not in ``valid``, or None when every key is valid.

    Args:
        data: the mapping read.
        valid: the keys valid at this place.
        path: where the mapping is (``'shape'``, ``'fingers[1]'``; '' for the top level).
        elsewhere: known keys that belong somewhere else: key -> where (``'inside "box"'``).
        what: the mapping's name in the sentence (default: its path, or "the top level").
    """
    valid = tuple(valid)
    here = what or (f'"{path}"' if path else 'the top level')
    for key in data:
        if key in valid:
            continue
        name = str(key)
        at = key_path(path, name)
        listed = ', '.join(valid)
        if elsewhere and name in elsewhere:
            return f'{at}: "{name}" belongs {elsewhere[name]}, not in {here} (valid in {here}: {listed})'
        close = difflib.get_close_matches(name, valid, n=1, cutoff=0.75)
        hint = f' (did you mean "{close[0]}"?)' if close else ''
        return f'{at}: unknown key "{name}"{hint}; valid in {here}: {listed}'
    return None
