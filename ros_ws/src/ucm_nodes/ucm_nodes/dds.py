"""The Fast DDS participant profile of every ucm process (ucm_nodes/dds_profile.xml).

Why (docs/ros_graph.md, "Start"): Fast DDS announces a new participant 5 times at 100 ms,
then every 3 s. Two participants find each other through these announcements only; one
that starts after the other's initial burst waits for its next periodic announcement, so in
about half of the runs the graph needed 1.3-2.8 s more before tick 0 (measured: built ->
tick 0 sent 0.30-2.83 s over 6 runs with Fast DDS's defaults, 0.31-0.39 s with the profile,
`scripts/bench ros --only startup`). The profile announces 20 times at 50 ms and then every
0.5 s, and makes every writer send its heartbeat every 0.1 s instead of 3 s (a sample a
reader missed is repaired that much sooner: before, a keep-last writer could drop it first,
docs/ros_graph.md "Recorder throughput"), with no heartbeat piggybacked on the data and
NACKs suppressed 10 ms after a send: a full writer history (transient local) made every
sample carry a heartbeat that every reader answered, and each reader of each sample woke
the writer's event thread (docs/ros_graph.md, "Cost per tick": a third of the wake-ups of
a lockstep tick); it sets no transport and no interface list, so it serves
``--discovery localhost`` and ``subnet`` alike.

Every ucm process gets it: the launcher puts it into each node's environment
(`ucm_bringup.launch.node_env`), and `use_ucm_dds_profile` sets it in the process itself
before ``rclpy.init`` (the nodes' shared ``main``, the recorder, the launcher in
single-process mode), so nodes started by hand (``python -m ucm_plants.<plant> ...``) get
it too. A profile file the user chose (``FASTRTPS_DEFAULT_PROFILES_FILE`` already set) is
kept.
"""

from __future__ import annotations

from collections.abc import MutableMapping
from importlib import resources
import os

#: the ucm participant profile (announcement periods only)
DDS_PROFILE = str(resources.files('ucm_nodes') / 'dds_profile.xml')
#: the variable Fast DDS 2.x (ROS 2 Jazzy) reads its default XML profiles file from
PROFILES_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'


def use_ucm_dds_profile(environ: MutableMapping[str, str] | None = None) -> str:
    """Point `environ` (default ``os.environ``, i.e. this process before ``rclpy.init``) at
    the ucm profile unless a profile file is already set; returns the file in force."""
    environ = os.environ if environ is None else environ
    return environ.setdefault(PROFILES_VARIABLE, DDS_PROFILE)
