"""ucm_controllers: the controller node (`controller_node`, one class for every controller of
the plant registry) with one ``python -m`` entry per controller (``energy``)."""
