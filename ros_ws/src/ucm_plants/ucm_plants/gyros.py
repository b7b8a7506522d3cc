"""The gyros plant node: ``python -m ucm_plants.gyros --ros-args --params-file F.yaml``.

Parameters: the gyros scenario schema (`ucm_dynamics.plants`), plus ``mode`` (lockstep |
realtime), ``controlled``, ``wait_matched`` and ``use_sim_time: true`` (`ucm_plants.plant_node`).
"""

from ucm_nodes.fast_exit import run_main
from ucm_plants.plant_node import plant_main


def main(args: list[str] | None = None) -> int:
    return plant_main('gyros', args)


if __name__ == '__main__':
    run_main(main)
