"""ucm_dynamics: the ROS-free physics core of ucm (numpy/scipy only).

Modules: ``fundamental`` (Udwadia-Kalaba solver), ``constraints`` (objectives as
``A q'' = b``), ``integrators`` (Verlet, modified Verlet, RK4, adaptive),
``lattice``/``gyro``/``beam`` (plant models) and ``scenarios`` (thesis examples).
"""
