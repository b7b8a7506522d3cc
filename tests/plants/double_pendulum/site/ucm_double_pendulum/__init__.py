"""A planar double pendulum as a ucm plant, registered from outside ucm (entry point
``ucm.plants``): the fourth plant, which lives only under tests/."""
