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
