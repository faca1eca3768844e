"""Seeded random serial chains (URDF text) for testing the set-valued dynamics on any arm.

Each chain has n revolute joints with random axes (aligned with a frame axis or not), random
joint origins and orientations, and physically valid inertials: every link's inertia is that of
a few point masses plus a solid box, so it is positive definite and satisfies the triangle
inequalities. The generator uses only ``rng`` (rule 10 of STYLE.md).
"""

from __future__ import annotations

import numpy as np

__all__ = ["random_chain_urdf"]


def _fmt(v) -> str:
    return " ".join(f"{float(x):.17g}" for x in np.atleast_1d(v))


def _random_inertia(rng: np.random.Generator, mass: float) -> tuple[np.ndarray, np.ndarray]:
    """(centre of mass (3,), inertia about it (3, 3)) of a box plus 3 point masses."""
    pts = rng.uniform(-0.15, 0.15, size=(3, 3))
    w = rng.dirichlet(np.ones(4)) * mass
    com = (w[:3, None] * pts).sum(axis=0) / w.sum()
    dims = rng.uniform(0.03, 0.2, size=3)
    I = np.diag([dims[1] ** 2 + dims[2] ** 2, dims[0] ** 2 + dims[2] ** 2,
                 dims[0] ** 2 + dims[1] ** 2]) * w[3] / 12.0
    for wi, p in zip(w[:3], pts, strict=True):
        d = p - com
        I = I + wi * (d @ d * np.eye(3) - np.outer(d, d))
    d = -com  # the box sits at the link origin
    I = I + w[3] * (d @ d * np.eye(3) - np.outer(d, d))
    return com, I


def random_chain_urdf(n: int, rng: np.random.Generator, name: str = "chain") -> str:
    """URDF text of a random serial chain of ``n`` revolute joints.

    Parameters
    ----------
    n : int
        Number of revolute joints (>= 1).
    rng : numpy.random.Generator
        The only source of randomness.
    name : str
        Robot name in the URDF.

    Returns
    -------
    str
        A URDF with links ``link0`` (base) .. ``link{n}``, joints ``joint1`` .. ``joint{n}``,
        limits: position ±(1.5..3) rad, speed 1..3 rad/s, torque 20..200 N m.
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    parts = [f'<?xml version="1.0"?>\n<robot name="{name}">', '  <link name="link0"/>']
    for i in range(1, n + 1):
        mass = float(rng.uniform(0.3, 6.0))
        com, I = _random_inertia(rng, mass)
        parts.append(
            f'  <link name="link{i}">\n    <inertial>\n'
            f'      <origin xyz="{_fmt(com)}" rpy="0 0 0"/>'
            f'\n      <mass value="{mass:.17g}"/>\n      <inertia ixx="{I[0, 0]:.17g}" '
            f'ixy="{I[0, 1]:.17g}" ixz="{I[0, 2]:.17g}" iyy="{I[1, 1]:.17g}" iyz="{I[1, 2]:.17g}"'
            f' izz="{I[2, 2]:.17g}"/>\n    </inertial>\n  </link>'
        )
        if rng.random() < 0.5:
            axis = np.eye(3)[rng.integers(3)]
        else:
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
        xyz = rng.uniform(-0.3, 0.3, size=3) if i > 1 else np.array([0.0, 0.0, 0.1])
        rpy = rng.uniform(-np.pi, np.pi, size=3) * (rng.random() < 0.7)
        lim = float(rng.uniform(1.5, 3.0))
        parts.append(
            f'  <joint name="joint{i}" type="revolute">\n    <parent link="link{i - 1}"/>\n'
            f'    <child link="link{i}"/>\n    <origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>\n'
            f'    <axis xyz="{_fmt(axis)}"/>\n    <limit lower="{-lim:.17g}" upper="{lim:.17g}" '
            f'velocity="{rng.uniform(1.0, 3.0):.17g}" effort="{rng.uniform(20, 200):.17g}"/>\n'
            '  </joint>'
        )
    parts.append("</robot>\n")
    return "\n".join(parts)
