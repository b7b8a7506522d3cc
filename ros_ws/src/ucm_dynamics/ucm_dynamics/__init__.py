"""ucm_dynamics: the ROS-free physics core of ucm (numpy, scipy, numba; never rclpy).

Modules: ``fundamental`` (Udwadia-Kalaba solver), ``constraints`` (objectives as
``A q'' = b``), ``integrators`` (Verlet, modified Verlet, RK4, adaptive), ``simulate``
(continuous and sample-and-hold closed loops), ``plants`` (the plant registry),
``recording`` (a recorded run as arrays), ``scenarios`` (thesis examples as data) and one
folder per plant (``lattice``, ``beam``) with its model, schema and registry entry.
"""
