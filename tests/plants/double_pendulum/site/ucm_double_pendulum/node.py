"""``python -m ucm_double_pendulum.node``: the plant node of the double pendulum."""

from ucm_nodes.fast_exit import run_main
from ucm_plants.plant_node import plant_main

if __name__ == '__main__':
    run_main(lambda args=None: plant_main('double_pendulum', args))
