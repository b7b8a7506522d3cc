"""The body frames a recording places in ``world`` (``/tf_static``, `ucm_msgs_py.tf`): one
function for the embedded run and for the recorder's parameters, so both write one message.
"""

from __future__ import annotations

import numpy as np

from ucm_msgs_py import tf, topics


def static_frames(scenario, run_id: str) -> tuple[list[str], np.ndarray] | None:
    """``(children, translations (f, 3) [m])``: each wrench frame (``<run id>/<body>``, as
    the controller stamps it) at its body's place at t = 0 (`Outputs.frames` at q0); None
    for a plant without frames or a run without a controller (no wrenches)."""
    outputs = scenario.spec.outputs
    if outputs.frames is None or scenario.controller is None:
        return None
    names = outputs.wrenches(scenario, np.zeros((1, scenario.q0.size)))[0]
    if not names:
        return None
    children = [topics.run_scoped(run_id, name) for name in names]
    return children, np.asarray(outputs.frames(scenario, scenario.q0), dtype=float)


def static_frames_param(scenarios: list, run_id: str) -> list[str]:
    """The recorder's ``tf_static`` parameter for the plants `scenarios` of one graph (a
    frame named twice: its first place; ``['']``: none, as ROS types an empty string list)."""
    places: dict[str, np.ndarray] = {}
    for scenario in scenarios:
        frames = static_frames(scenario, run_id)
        for child, where in zip(*(frames or ([], [])), strict=True):
            places.setdefault(child, where)
    return tf.frames_param(list(places), np.array(list(places.values()))) if places else ['']


def write_static(writer, children: list[str], translations: np.ndarray) -> None:
    """Record the frames on ``/tf_static`` at log time 0 (transient local, depth 1, as tf2's
    static broadcaster offers it): the embedded run and the recorder alike."""
    from ucm_msgs_py import qos

    channel = writer.register(tf.TF_STATIC, tf.TF_MESSAGE_TYPE, qos.STATIC)
    writer.write_raw(channel, tf.encode_tf_static(0, children, translations), 0)
