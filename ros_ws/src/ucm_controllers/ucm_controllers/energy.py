"""Energy controller node (``python -m ucm_controllers.energy --ros-args --params-file F``).

Drives the lattice energy to H* (spec lattice_and_gyros.md §2.5): the law is the scenario's
`ucm_dynamics.lattice.control.EnergyLaw`, with ``control.solver`` = ``closed_form``
(eq. 3.18, ``F_C = -α0 (H - H*) C^T C M q'``) or ``uk`` (the general fundamental equation
with A, b of eq. 3.15, `ucm_dynamics.fundamental`). Parameters: the lattice scenario schema
and ``use_sim_time: true`` (`ucm_controllers.controller_node`).
"""

from ucm_controllers.controller_node import controller_main
from ucm_nodes.fast_exit import run_main


def main(args: list[str] | None = None) -> int:
    return controller_main('lattice', 'energy', args)


if __name__ == '__main__':
    run_main(main)
