"""Energy controller node (``python -m ucm_controllers.energy --ros-args --params-file F``).

Drives the lattice energy to H* (spec lattice_and_gyros.md §2.5): the law is the scenario's
`ucm_dynamics.lattice.control.EnergyLaw`, with ``control.solver`` = ``closed_form``
(eq. 3.18, ``F_C = -α0 (H - H*) C^T C M q'``) or ``uk`` (the general fundamental equation
with A, b of eq. 3.15, `ucm_dynamics.fundamental`). Parameters: the lattice scenario schema
and ``use_sim_time: true``.
"""

from __future__ import annotations

import sys

from ucm_controllers.controller_node import ControllerNode
from ucm_plants.node_main import run_node


class EnergyController(ControllerNode):
    """Energy control of a lattice by constraint (thesis Sec. 3.4)."""

    plant = 'lattice'

    def __init__(self, **node_kwargs):
        super().__init__('energy', **node_kwargs)

    def make_law(self, scenario):
        if scenario.data['control']['law'] != 'energy':
            raise ValueError(
                f"`control.law` must be 'energy' for this node, got "
                f'{scenario.data["control"]["law"]!r}'
            )
        return scenario.law


def main(args: list[str] | None = None) -> int:
    return run_node('energy', EnergyController, args)


if __name__ == '__main__':
    sys.exit(main())
