"""The generic controller of a written objective, for any plant
(``python -m ucm_controllers.constraints --ros-args --params-file F``).

The law is the scenario's ``control.law: constraints`` (`ucm_dynamics.objectives`): the UK
force of the rows in ``control.constraints`` on the plant named by the ``plant`` parameter.
Publishes ``/<plant>/control``, ``/<plant>/wrench`` (none) and ``/objective/constraint_error``
(each row's phi or psi and phi', named by label; `ucm_controllers.controller_node`).
"""

from ucm_controllers.controller_node import ControllerNode
from ucm_dynamics.scenarios import OBJECTIVE_CONTROLLER
from ucm_dynamics.scenarios.schema import OBJECTIVE_LAW
from ucm_nodes.fast_exit import run_main
from ucm_nodes.main import run_node


def main(args: list[str] | None = None) -> int:
    return run_node(OBJECTIVE_CONTROLLER.node, lambda: ControllerNode(None, OBJECTIVE_LAW), args)


if __name__ == '__main__':
    run_main(main)
