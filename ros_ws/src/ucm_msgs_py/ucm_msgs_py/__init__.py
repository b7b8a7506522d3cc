"""ucm_msgs_py."""
