"""Lattice plant node (``python -m ucm_plants.lattice --ros-args --params-file F.yaml``).

Parameters: the lattice scenario schema (`ucm_dynamics.scenarios.ros_parameter_specs`), plus
``mode`` (lockstep | realtime) and ``use_sim_time: true``. One interval of the plant is
`ucm_dynamics.simulate.advance_held` — the function the embedded sampled-data run calls — so a
lockstep run reproduces ``ucm run --mode embedded --control-period P`` bit for bit.

Views: wrench = force.x on each actuated mass ``m<i>`` (1-based) [N]; energy = kinetic,
potential, total (H) and target (H*) [J].
"""

from __future__ import annotations

import sys

import numpy as np

from ucm_dynamics.simulate import advance_held
from ucm_plants.node_main import run_node
from ucm_plants.plant_node import PlantNode


class LatticePlant(PlantNode):
    """The Toda/FPU lattice of the thesis, ch. 3 (spec lattice_and_gyros.md §2)."""

    plant = 'lattice'

    def __init__(self, **node_kwargs):
        super().__init__('lattice', **node_kwargs)
        self.model = self.scenario.model
        self.live_change(self.scenario)

    def live_change(self, scenario) -> None:
        # only the target of the energy diagnostic follows a live control.h_star
        self.h_star = float(getattr(scenario.law, 'h_star', 0.0))

    def advance(self, u, t0, t1, q, v):
        q1, v1, _ = advance_held(self.model, u, t0, t1, q, v, self.scenario.integrator)
        return q1, v1

    def wrench_view(self, u):
        forces = np.zeros((self.actuated.size, 3))
        forces[:, 0] = u[self.actuated]
        return self.actuated_names, forces, np.zeros_like(forces)

    def energies(self, q, v):
        return {**self.model.energies(q, v), 'target': self.h_star}


def main(args: list[str] | None = None) -> int:
    return run_node('lattice', LatticePlant, args)


if __name__ == '__main__':
    sys.exit(main())
