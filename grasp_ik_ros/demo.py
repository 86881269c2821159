"""Placeholder of ``make demo`` (replaced by the demo's author)."""

import sys


def main() -> int:
    """Say that the demo is not there yet.

    Returns:
        The exit status, 0.
    """
    print('demo not yet available')
    return 0


if __name__ == '__main__':
    sys.exit(main())
