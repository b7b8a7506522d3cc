"""ucm_controllers."""
