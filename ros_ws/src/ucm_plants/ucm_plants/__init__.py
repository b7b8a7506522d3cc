"""ucm_plants."""
