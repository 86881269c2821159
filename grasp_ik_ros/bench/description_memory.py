"""Benchmark: peak memory of loading a robot description, from small to the limits, and of refusing a larger one.

Run (from the repository)::

    .venv/bin/python -m grasp_ik_ros.bench.description_memory
    .venv/bin/python -m grasp_ik_ros.bench.description_memory --joints 20 1000 --refused 20000 --json out.json

Each size runs in a fresh process: a chain of revolute joints (every joint moves both contacts, the
worst case for the kinematics; neighbouring axes not parallel), a two-finger hand description at its
last two links; ``load_robot`` then ``partial_ik`` (the pruning's sampled FK and the compiled
completion's warm-up). Printed: the peak resident memory (``ru_maxrss``) after the imports and after
loading, the load time, and for ``--refused`` sizes the one-line refusal. Numbers are this machine's.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile

#: The process of one measurement: argv = folder, joints; prints one JSON line.
_ONE = """
import json, resource, sys, time
from pathlib import Path
import grasp_ik_ros.robots.urdf.compiled  # numba loaded before the baseline
from grasp_ik_ros.errors import GraspIKError
from grasp_ik_ros.robots.loading import load_robot
folder, joints = Path(sys.argv[1]), int(sys.argv[2])
axes = ('1 0 0', '0 1 0', '0 0 1')
rows = ['<robot name="chain">', '<link name="l0"/>']
for i in range(1, joints + 1):
    rows.append(f'<link name="l{i}"/><joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/>'
                f'<origin xyz="0 0 0.01"/><axis xyz="{axes[i % 3]}"/><limit lower="-1" upper="1"/></joint>')
(folder / 'r.urdf').write_text('\\n'.join(rows + ['</robot>']))
(folder / 'h.yaml').write_text(f'base_frame: l0\\nfingers:\\n  - {{name: a, tip_link: l{joints}}}\\n'
                               f'  - {{name: b, tip_link: l{joints - 1}}}\\n')
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t = time.perf_counter()
try:
    load_robot(folder / 'r.urdf', folder / 'h.yaml').partial_ik(0.5)
    refused = ''
except GraspIKError as exc:
    refused = str(exc)
print(json.dumps({'joints': joints, 'imports_mb': before / 1024, 'peak_mb': resource.getrusage(
    resource.RUSAGE_SELF).ru_maxrss / 1024, 'seconds': time.perf_counter() - t, 'refused': refused}))
"""


def measure(joints: int) -> dict:
    """One size in a fresh process."""
    with tempfile.TemporaryDirectory() as folder:
        out = subprocess.run([sys.executable, '-c', _ONE, folder, str(joints)], capture_output=True, text=True,
                             timeout=1800)
    if out.returncode != 0:
        return {'joints': joints, 'error': out.stderr.strip().splitlines()[-1:]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    """Measure and print one line per size."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--joints', type=int, nargs='+', default=[20, 250, 500, 1000],
                        help='legal chain sizes (default: 20 250 500 1000; the limit is MAX_URDF_JOINTS)')
    parser.add_argument('--refused', type=int, nargs='*', default=[20_000], help='sizes over the limit')
    parser.add_argument('--json', metavar='FILE', help='write the rows as JSON too')
    args = parser.parse_args(argv)
    rows = [measure(n) for n in [*args.joints, *args.refused]]
    print(f'{"joints":>7} {"imports MB":>10} {"peak MB":>8} {"load s":>7}  refused')
    for r in rows:
        if 'error' in r:
            print(f'{r["joints"]:>7} failed: {r["error"]}')
            continue
        print(f'{r["joints"]:>7} {r["imports_mb"]:>10.0f} {r["peak_mb"]:>8.0f} {r["seconds"]:>7.2f}  '
              f'{r["refused"][:110]}')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as handle:
            json.dump(rows, handle, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
