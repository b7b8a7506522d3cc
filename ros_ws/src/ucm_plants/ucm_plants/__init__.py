"""ucm_plants: the plant node (`plant_node`, one class for every registered plant, with one
``python -m`` entry per plant: ``lattice``, ``beam``) and the sim clock node (`sim_clock`,
with its command-line controller `clock_ctl`)."""
