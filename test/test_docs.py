"""The docs cannot rot: every command in README.md and docs/*.md runs here, every link and image resolves.

A fenced block's info string says what it is:

- ```` ```bash ````: runs to the end (``bash -e``, exit status 0) in a scratch folder that links the
  repository's files, with ``.venv/bin/`` meaning the venv running the tests;
- ```` ```bash daemon ````: each line starts a long-running program (the node) that must print
  ``ready`` and then stop cleanly on SIGINT;
- ```` ```bash make ````: each line is ``make <target>``, checked with ``make -n <target>`` (``make test``
  cannot run inside the tests);
- ```` ```bash ros-install ````: needs a ROS install: checked for its syntax (``bash -n``), and every
  ``ros2 run grasp_ik_ros X`` names an entry point, every ``-p name:=value`` a node parameter and every
  ``/grasp_ik_node/x`` service one the node offers;
- ```` ```python ````: runs like a bash block; ```` ```python sketch ````: an excerpt (not run: it needs a
  running node or names of the reader's own); ```` ```json ````: must parse.

Any other shell-like block (``sh``, ``shell``, ``console``) fails the test: say which of the above it is.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from grasp_ik_ros.ros.parameters import parameter_table

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / 'README.md', *sorted((REPO / 'docs').glob('*.md'))]
FENCE = re.compile(r'^```([^\n`]*)\n(.*?)^```\s*$', re.MULTILINE | re.DOTALL)
SHELL_WORDS = {'sh', 'shell', 'console', 'zsh'}
KINDS = {'bash', 'bash daemon', 'bash make', 'bash ros-install', 'python', 'python sketch', 'json'}
#: The node's services (a ``ros2 service call`` must name one of them).
SERVICES = {'solve', 'record_example', 'reload_examples'}


def _blocks() -> list[tuple[str, str, str, int]]:
    """Every fenced block of the docs: ``(file, kind, text, line)``."""
    out = []
    for path in DOCS:
        text = path.read_text()
        for m in FENCE.finditer(text):
            kind = ' '.join(m.group(1).split())
            out.append((str(path.relative_to(REPO)), kind, m.group(2), text[:m.start()].count('\n') + 1))
    return out


BLOCKS = _blocks()


def _of(*kinds: str) -> list:
    return [pytest.param(text, id=f'{name}:{line}') for name, kind, text, line in BLOCKS if kind in kinds]


def test_every_shell_block_says_what_it_is():
    unmarked = [f'{name}:{line} ```{kind}' for name, kind, _, line in BLOCKS
                if kind.split(' ')[0] in SHELL_WORDS or (kind.startswith('bash') and kind not in KINDS)]
    assert not unmarked, f'mark these blocks as one of {sorted(KINDS)}: {unmarked}'
    assert len(_of('bash')) >= 3 and _of('bash ros-install') and _of('bash daemon') and _of('python')


@pytest.fixture
def scratch(tmp_path) -> Path:
    """A folder linking the repository's top-level files, so commands read the repo and write here."""
    for entry in REPO.iterdir():
        if entry.name not in ('.git', 'bench_results'):
            (tmp_path / entry.name).symlink_to(entry)
    return tmp_path


def _venv(text: str) -> str:
    return text.replace('.venv/bin/', f'{Path(sys.executable).parent}/')


@pytest.mark.slow
@pytest.mark.parametrize('text', _of('bash'))
def test_bash_block_runs(text, scratch):
    out = subprocess.run(['bash', '-e', '-c', _venv(text)], cwd=scratch, capture_output=True, text=True,
                         timeout=300, env=os.environ.copy())
    assert out.returncode == 0, f'{text}\n--- stdout\n{out.stdout[-3000:]}\n--- stderr\n{out.stderr[-3000:]}'


@pytest.mark.slow
@pytest.mark.parametrize('text', _of('python'))
def test_python_block_runs(text, scratch):
    out = subprocess.run([sys.executable, '-c', text], cwd=scratch, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, f'{text}\n--- stdout\n{out.stdout[-3000:]}\n--- stderr\n{out.stderr[-3000:]}'


def _commands(text: str) -> list[str]:
    """The block's commands: comment-only lines dropped, backslash continuations joined."""
    joined = re.sub(r'\\\n\s*', ' ', text)
    return [line.split(' #')[0].strip() for line in joined.splitlines() if line.strip() and
            not line.strip().startswith('#')]


@pytest.mark.slow
@pytest.mark.parametrize('text', _of('bash daemon'))
def test_daemon_block_becomes_ready_and_stops(text, scratch):
    for command in _commands(text):
        proc = subprocess.Popen(['bash', '-c', f'exec {_venv(command)}'], cwd=scratch, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, env=os.environ.copy())
        lines, deadline = [], time.monotonic() + 90
        try:
            while time.monotonic() < deadline:
                line = proc.stdout.readline()
                if not line:
                    break
                lines.append(line)
                if 'ready' in line:
                    break
            assert any('ready' in line for line in lines), f'{command}: never ready\n' + ''.join(lines)[-3000:]
            proc.send_signal(signal.SIGINT)
            assert proc.wait(timeout=30) == 0, f'{command}: SIGINT did not stop it cleanly'
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)


@pytest.mark.parametrize('text', _of('bash make'))
def test_make_block_names_real_targets(text):
    for command in _commands(text):
        words = command.split()
        assert words[0] == 'make' and len(words) == 2, f'a make block holds "make <target>" lines: {command!r}'
        out = subprocess.run(['make', '-n', words[1]], cwd=REPO, capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, f'make -n {words[1]}: {out.stderr}'


def test_a_ros_install_gets_every_runtime_dependency():
    """Each of setup.py's install_requires: a package.xml exec_depend, or in the README's pip line and package.xml.

    colcon does not install install_requires: a workspace user installs what rosdep cannot by the README's line.
    """
    setup = (REPO / 'setup.py').read_text()
    needed = re.findall(r"'([\w.-]+)'", re.search(r'install_requires=\[([^]]*)\]', setup).group(1))
    package = (REPO / 'package.xml').read_text()
    rosdep = set(re.findall(r'<exec_depend>python3-([\w.-]+)</exec_depend>', package))
    listed = set(re.findall(r'^\s+([\w.-]+)\s{2,}', package.split('pip dependencies', 1)[1].split('-->')[0], re.M))
    pip = set()
    for text in (text for _name, kind, text, _line in BLOCKS if kind == 'bash ros-install'):
        for command in _commands(text):
            if command.startswith('pip install '):
                pip |= set(command.split()[2:])
    for name in needed:
        assert name in rosdep or name in pip, f'{name}: neither a rosdep key in package.xml nor in the README pip line'
        assert name in rosdep or name in listed, f"{name}: not in package.xml's list of pip dependencies"


@pytest.mark.parametrize('text', _of('bash ros-install'))
def test_ros_install_block_is_valid(text):
    assert subprocess.run(['bash', '-n', '-c', text], capture_output=True).returncode == 0, text
    entry_points = set(re.findall(r"'([\w-]+) = grasp_ik_ros", (REPO / 'setup.py').read_text()))
    parameters = {row.name for row in parameter_table()}
    for command in _commands(text):
        for exe in re.findall(r'ros2 run grasp_ik_ros (\S+)', command):
            assert exe in entry_points, f'{exe}: not an entry point of setup.py ({sorted(entry_points)})'
        for name in re.findall(r'-p (\w+):=', command):
            assert name in parameters, f'-p {name}: not a parameter of the node'
        for service in re.findall(r'ros2 service call /grasp_ik_node/(\w+)', command):
            assert service in SERVICES, f'/grasp_ik_node/{service}: not a service of the node ({sorted(SERVICES)})'


@pytest.mark.parametrize('text', _of('json'))
def test_json_block_parses(text):
    json.loads(text)


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    text = re.sub(r'[^\w\- ]', '', heading.strip().lower().replace('`', ''))
    return text.replace(' ', '-')


def _anchors(path: Path) -> set[str]:
    text = FENCE.sub('', path.read_text())
    return {_slug(m.group(1)) for m in re.finditer(r'^#+\s+(.*)$', text, re.MULTILINE)}


LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)\)')


def test_every_link_and_image_resolves():
    broken = []
    for path in DOCS:
        text = FENCE.sub('', path.read_text())
        for target in LINK.findall(text):
            if re.match(r'[a-z]+://', target) or target.startswith('mailto:'):
                continue  # the web is not checked (no network in the tests)
            file_part, _, anchor = target.partition('#')
            resolved = path if not file_part else (path.parent / file_part).resolve()
            if not resolved.exists():
                broken.append(f'{path.relative_to(REPO)}: {target} (no such file)')
            elif anchor and resolved.suffix == '.md' and anchor not in _anchors(resolved):
                broken.append(f'{path.relative_to(REPO)}: {target} (no heading #{anchor})')
    assert not broken, '\n'.join(broken)


#: Longest paragraph or list item (lines) of the docs a newcomer reads first (issue 25: about 8).
MAX_PARAGRAPH_LINES = 8


def _long_paragraphs(text: str) -> list[str]:
    """Paragraphs and list items longer than :data:`MAX_PARAGRAPH_LINES` (code blocks and tables aside)."""
    long = []
    for paragraph in FENCE.sub('', text).split('\n\n'):
        lines = [line for line in paragraph.splitlines() if line.strip() and not line.lstrip().startswith('|')]
        items: list[list[str]] = []
        for line in lines:
            if not items or re.match(r'\s*([-*]|\d+\.) ', line):
                items.append([])
            items[-1].append(line)
        long += [item[0][:70] for item in items if len(item) > MAX_PARAGRAPH_LINES]
    return long


@pytest.mark.parametrize('name', ['README.md', 'docs/DESIGN.md'])
def test_no_paragraph_is_longer_than_eight_lines(name):
    assert not _long_paragraphs((REPO / name).read_text())
    assert _long_paragraphs('\n'.join(['a line'] * 9)) and not _long_paragraphs('- a\n' * 9)


def test_the_link_check_finds_a_broken_link(tmp_path):
    assert _slug("The node's interface") == 'the-nodes-interface'
    assert _slug('Calling the node') in _anchors(REPO / 'docs' / 'node.md')
    assert not LINK.findall('no link here') and LINK.findall('see [x](docs/missing.md)') == ['docs/missing.md']
