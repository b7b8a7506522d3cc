"""Synchronisation controller node (``python -m ucm_controllers.sync --ros-args --params-file F``).

Synchronises every slave gyroscope to the master exactly (spec lattice_and_gyros.md §3.4-3.5):
the law is the scenario's `ucm_dynamics.gyro.control.SyncLaw` (closed form eq. 4.15, or the
general fundamental equation with A, b of eq. 4.12 with ``control.solver: uk``), so the error
obeys e'' + c e' + k e = 0. Publishes ``/gyros/control``, ``/gyros/wrench`` (torque about each
slave's nodal axis) and ``/sync/constraint_error`` (`ucm_controllers.controller_node`).
"""

from ucm_controllers.controller_node import controller_main
from ucm_nodes.fast_exit import run_main


def main(args: list[str] | None = None) -> int:
    return controller_main('gyros', 'sync', args)


if __name__ == '__main__':
    run_main(main)
