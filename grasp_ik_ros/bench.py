"""Placeholder of ``make bench`` (replaced by the benchmark's author)."""

import sys


def main() -> int:
    """Say that the benchmark is not there yet.

    Returns:
        The exit status, 0.
    """
    print('bench not yet available')
    return 0


if __name__ == '__main__':
    sys.exit(main())
