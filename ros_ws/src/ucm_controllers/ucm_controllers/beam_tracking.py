"""Beam tracking controller (``python -m ucm_controllers.beam_tracking --ros-args ...``).

Makes the ANCF cantilever meet its nodal constraints (beam spec §12: fixed coordinates, a node
held or moved on a circle) with the fundamental equation in reduced coordinates,
``Q_c = A_f^T (A_f M_f^-1 A_f^T)^+ (b_f - A_f a_f)`` (`ucm_dynamics.beam.control`). Publishes
``/beam/control`` (the generalised force on every coordinate it acts on, gradients
included), ``/beam/wrench`` (the force on each actuated node's position coordinates, frame
``node<k>``) and ``/beam_tracking/constraint_error`` (phi, phi' per row).
"""

from ucm_controllers.controller_node import controller_main
from ucm_nodes.fast_exit import run_main


def main(args: list[str] | None = None) -> int:
    return controller_main('beam', 'tracking', args)


if __name__ == '__main__':
    run_main(main)
