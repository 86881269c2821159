"""The lint check: ruff (pycodestyle, pyflakes, isort, Google-style pydocstyle, bugbear, pyupgrade).

The rules live in ``pyproject.toml``; this runs the ruff of the venv under test.
"""

import subprocess
import sys


def test_ruff_check_is_clean(repo_root, ros_env):
    result = subprocess.run(
        [sys.executable, '-m', 'ruff', 'check', '--no-cache', '--output-format', 'full', '.'],
        cwd=repo_root,
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, f'ruff check found problems:\n{result.stdout}{result.stderr}'
