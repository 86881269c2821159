"""The progress bar of a long ``grasp-ik solve`` batch on standard error (tqdm): lines done, rate, time left.

Shown only when standard error is a terminal and ``--quiet`` is not given; it counts input lines
(blank ones too), against the file's line count when the input is a file.
"""

from __future__ import annotations

import os
import sys


def shown(quiet: bool) -> bool:
    """Whether a progress bar is drawn: not ``--quiet`` and standard error is a terminal."""
    return not quiet and sys.stderr.isatty()


def count_lines(path: str) -> int | None:
    """The number of lines of a regular file (the last one without a newline counts), None for standard input."""
    if path == '-' or not os.path.isfile(path):
        return None
    lines, tail = 0, b'\n'
    with open(path, 'rb') as handle:
        while block := handle.read(1 << 20):
            lines += block.count(b'\n')
            tail = block[-1:]
    return lines + (tail != b'\n')


class Bar:
    """A tqdm bar of input lines (nothing at all when not ``enabled``)."""

    def __init__(self, total: int | None, initial: int, enabled: bool):
        """Start at ``initial`` lines (those a resumed run kept) of ``total`` (None: unknown)."""
        self.done = initial
        self._bar = None
        if enabled:
            from tqdm import tqdm

            self._bar = tqdm(total=total, initial=initial, unit=' lines', file=sys.stderr, dynamic_ncols=True,
                             smoothing=0.1, desc='grasp-ik solve')

    def advance_to(self, line: int) -> None:
        """The input has been answered up to ``line``."""
        if self._bar is not None and line > self.done:
            self._bar.update(line - self.done)
        self.done = max(self.done, line)

    def close(self) -> None:
        """Draw the last state and leave the line."""
        if self._bar is not None:
            self._bar.close()
