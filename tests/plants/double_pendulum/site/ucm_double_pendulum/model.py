"""A planar double pendulum in its two joint angles, under gravity.

Two point masses ``m1``, ``m2`` [kg] on massless rigid links ``l1``, ``l2`` [m], gravity
``g`` [m/s²] along -z. The coordinates are the joint angles: ``shoulder`` θ1, the first
link's angle from the downward vertical, and ``elbow`` θ2, the second link's angle relative
to the first [rad]. With c2 = cos θ2 and h = m2 l1 l2 sin θ2 the mass matrix is dense and
depends on the configuration:

    M(θ) = [[(m1 + m2) l1² + m2 l2² + 2 m2 l1 l2 c2,  m2 l2² + m2 l1 l2 c2],
            [m2 l2² + m2 l1 l2 c2,                    m2 l2²             ]]   [kg m²]

and the applied generalised force (M θ'' = F + u) is

    F1 = h (2 θ1' θ2' + θ2'²) - (m1 + m2) g l1 sin θ1 - m2 g l2 sin(θ1 + θ2)
    F2 = -h θ1'² - m2 g l2 sin(θ1 + θ2)                                      [N m].

Energies: T = ½ θ'ᵀ M θ', V = -(m1 + m2) g l1 cos θ1 - m2 g l2 cos(θ1 + θ2) [J].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ucm_dynamics.system import MassOperator, System


@dataclass(frozen=True, eq=False)
class DoublePendulum(System):
    """The double pendulum's physics (module docstring); SI units."""

    m1: float = 1.0
    m2: float = 1.0
    l1: float = 1.0
    l2: float = 1.0
    g: float = 9.81
    names: tuple[str, ...] = ('shoulder', 'elbow')

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(θ) [kg m²]: (2, 2) for q (2,), (k, 2, 2) for a batch q (k, 2)."""
        q = np.asarray(q, dtype=float)
        c2 = np.cos(q[..., 1])
        m22 = np.full_like(c2, self.m2 * self.l2 * self.l2)
        m12 = m22 + self.m2 * self.l1 * self.l2 * c2
        m11 = (
            (self.m1 + self.m2) * self.l1 * self.l1 + m22 + 2.0 * self.m2 * self.l1 * self.l2 * c2
        )
        return np.stack((np.stack((m11, m12), -1), np.stack((m12, m22), -1)), -2)

    def mass(self, q: np.ndarray) -> MassOperator:
        return MassOperator.dense(self.mass_matrix(q))

    def applied_force(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """F(θ, θ') [N m] (module docstring); q, v (2,) or a batch (k, 2)."""
        m1, m2, l1, l2, g = self.m1, self.m2, self.l1, self.l2, self.g
        h = m2 * l1 * l2 * np.sin(q[..., 1])
        gravity_2 = m2 * g * l2 * np.sin(q[..., 0] + q[..., 1])
        first = (
            h * (2.0 * v[..., 0] * v[..., 1] + v[..., 1] * v[..., 1])
            - (m1 + m2) * g * l1 * np.sin(q[..., 0])
            - gravity_2
        )
        second = -h * v[..., 0] * v[..., 0] - gravity_2
        return np.stack((first, second), -1)

    def energies(self, q: np.ndarray, v: np.ndarray) -> dict:
        """Kinetic, potential and total energy [J] of one state (floats) or a batch
        (arrays (k,)); elementwise, so a row of a batch equals the state alone bit for bit."""
        m1, m2, l1, l2, g = self.m1, self.m2, self.l1, self.l2, self.g
        w1, w2 = v[..., 0], v[..., 1]
        c2 = np.cos(q[..., 1])
        kinetic = 0.5 * (
            ((m1 + m2) * l1 * l1 + m2 * l2 * l2 + 2.0 * m2 * l1 * l2 * c2) * w1 * w1
            + 2.0 * (m2 * l2 * l2 + m2 * l1 * l2 * c2) * w1 * w2
            + m2 * l2 * l2 * w2 * w2
        )
        potential = -(m1 + m2) * g * l1 * np.cos(q[..., 0]) - m2 * g * l2 * np.cos(
            q[..., 0] + q[..., 1]
        )
        return {'kinetic': kinetic, 'potential': potential, 'total': kinetic + potential}

    def positions(self, q: np.ndarray) -> np.ndarray:
        """The two masses' positions (x, z) [m] of one configuration: (2, 2)."""
        elbow = np.array([self.l1 * np.sin(q[0]), -self.l1 * np.cos(q[0])])
        tip = elbow + np.array([self.l2 * np.sin(q[0] + q[1]), -self.l2 * np.cos(q[0] + q[1])])
        return np.stack((elbow, tip))
