"""ucm_nodes: what every ucm node shares (plants, controllers, the sim clock, the recorder).

Modules: ``main`` (the Jazzy-form `run_node`), ``halt`` (a signal or a failed callback stops a
node in one line), ``executors`` (the one executor choice),
``params`` (scenario parameters declared from the plant's schema, ``'/topic=count'``
lists), ``gate`` (hold the first messages until every reader is matched).
"""
