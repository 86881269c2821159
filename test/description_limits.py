"""Robot descriptions of any size for the limits' tests (test/robots/urdf/test_urdf_limits.py, test/cli/...)."""

AXES = ('1 0 0', '0 1 0', '0 0 1')  # no two neighbours parallel: no elbow-like posture joints


def chain_urdf(joints: int, links: int | None = None, padding: int = 0) -> str:
    """A chain of ``joints`` revolute joints (``links``: unjoined links too; ``padding``: a comment)."""
    out = ['<?xml version="1.0"?>', '<robot name="chain">', '<link name="l0"/>']
    for i in range(1, joints + 1):
        out.append(f'<link name="l{i}"/><joint name="j{i}" type="revolute"><parent link="l{i - 1}"/>'
                   f'<child link="l{i}"/><origin xyz="0 0 0.01"/><axis xyz="{AXES[i % 3]}"/>'
                   '<limit lower="-1" upper="1"/></joint>')
    out += [f'<link name="extra{i}"/>' for i in range((links or 0) - joints - 1)]
    if padding:
        out.append(f'<!-- {"x" * padding} -->')
    return '\n'.join(out + ['</robot>'])


def hand_yaml(tips, base='l0', extra=''):
    fingers = ''.join(f'  - name: f{i}\n    tip_link: {tip}\n' for i, tip in enumerate(tips))
    return f'base_frame: {base}\nfingers:\n{fingers}{extra}'


def over_limit_urdf(what: str) -> str:
    """A URDF one over the ``'joints'``, ``'links'`` or ``'bytes'`` limit (its last link of a chain: l3 or l1001)."""
    from grasp_ik_ros.robots.urdf.description import MAX_URDF_BYTES, MAX_URDF_JOINTS, MAX_URDF_LINKS

    if what == 'joints':
        return chain_urdf(MAX_URDF_JOINTS + 1)
    return chain_urdf(3, links=MAX_URDF_LINKS + 1) if what == 'links' else chain_urdf(3, padding=MAX_URDF_BYTES)


def peak_kb() -> int:
    """This process's peak resident memory (kB) since it started its program.

    ``/proc/self/status`` VmHWM on Linux: ``ru_maxrss`` keeps the maximum across ``execve``, so a child started
    from a large test process (``subprocess`` forks or vforks it) would report its parent's resident memory.
    """
    try:
        with open('/proc/self/status', encoding='ascii') as status:
            for line in status:
                if line.startswith('VmHWM:'):
                    return int(line.split()[1])
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
