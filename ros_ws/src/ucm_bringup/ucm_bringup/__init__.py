"""ucm_bringup."""
