"""The body frames of a recording (``/tf``, `ucm_msgs_py.tf`): one `BodyFrames` per plant
gives the TFMessage of each recorded state, for the embedded run (from the states it
integrates) and for the recorder (from the states it receives), so both write one message.

Each recorded instant of a controlled run gets one ``/tf`` message stamped and logged at its
stamp, with a transform ``world`` -> ``<run id>/<body>`` for each wrench frame, at the body's
place in that state (`ucm_dynamics.outputs.Outputs.frames`), no rotation: a wrench's
components are world axes. In a ROS run the launcher hands the recorder each plant's
scenario (the ``tf_from`` parameter, `tf_from_param`), and the recorder rebuilds the same
`BodyFrames` (`parse_tf_from`): tf2_msgs has no wheel, so no node publishes ``/tf``.
"""

from __future__ import annotations

from collections.abc import Iterable
import json

import numpy as np

from ucm_msgs_py import cdr, tf, topics


class BodyFrames:
    """The ``/tf`` messages of one plant's states in a run `run_id`.

    Parameters
    ----------
    scenario : Scenario
        With a plant that declares `Outputs.frames` and a controller (wrenches).
    run_id : str
        The run id that scopes the wrench frames (``<run id>/<body>``) and that the states
        carry in ``header.frame_id``.
    bodies : list of str
        The wrench frames (`Outputs.wrenches`' names), in the order `Outputs.frames` gives.
    """

    def __init__(self, scenario, run_id: str, bodies: list[str]) -> None:
        self.scenario = scenario
        self.frames = scenario.spec.outputs.frames
        self.children = [topics.run_scoped(run_id, body) for body in bodies]
        self.encoder = tf.TFEncoder(self.children)
        # the plant's state message (`ucm_msgs_py.run_encoders.PlantEncoders`)
        self.state_layout = cdr.joint_state_layout(scenario.coordinate_names, run_id)

    def rows(self, stamps_ns: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The TFMessages of k states ``q`` (k, n) stamped `stamps_ns` (k,): ``(k, size)``
        uint8, row i the message of state i."""
        return self.encoder.encode_batch(stamps_ns, self.frames(self.scenario, q))

    def from_states(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(mask, tf rows)`` of state messages `rows` (k, size) uint8: the TFMessages of
        the rows that are this plant's state (`mask`), from their stamps and positions."""
        layout = self.state_layout
        if rows.shape[1] != layout.size:
            return np.zeros(len(rows), bool), np.empty((0, self.encoder.size), np.uint8)
        # every structure byte, row by row: one struct call each (a few times cheaper than
        # `Layout.check_rows` for the batches of a flush, ~10 states)
        ok = np.fromiter(map(layout.matches, rows), bool, len(rows))
        mine = rows if ok.all() else rows[ok]
        q = layout.block_views(mine)[0]
        return ok, self.rows(cdr.stamps_of_rows(mine), q)


def body_frames(scenario, run_id: str) -> BodyFrames | None:
    """The frames of `scenario`'s run: None for a plant without frames or a run without a
    controller (no wrenches to place)."""
    if scenario.spec.outputs.frames is None or scenario.controller is None:
        return None
    bodies = scenario.spec.outputs.wrenches(scenario, np.zeros((1, scenario.q0.size)))[0]
    return BodyFrames(scenario, run_id, list(bodies)) if bodies else None


def register(writer) -> int:
    """The ``/tf`` channel of `writer` (offered as tf2's broadcaster offers it)."""
    return writer.register(tf.TF, tf.TF_MESSAGE_TYPE, tf.TF_QOS)


def tf_from_param(plants: Iterable[tuple[str, object]], run_id: str) -> list[str]:
    """The recorder's ``tf_from`` parameter for the plants of one graph, ``(state topic,
    scenario)`` each: ``'<state topic>=<the scenario's flat ROS parameters as JSON>'`` for
    every plant with frames (`body_frames`); ``['']``: none (ROS types no empty list)."""
    entries = [
        f'{topic}={json.dumps(scenario.to_ros_params())}'
        for topic, scenario in plants
        if body_frames(scenario, run_id) is not None
    ]
    return entries or ['']


def parse_tf_from(entries: list[str], run_id: str) -> dict[str, BodyFrames]:
    """``{state topic (as given): BodyFrames}`` of `tf_from_param`'s entries; ValueError
    (one line naming ``tf_from``) for an entry that is not ``'topic=<scenario JSON>'`` of a
    plant with frames."""
    if not entries:
        return {}
    from ucm_dynamics.scenarios import from_ros_params  # the plants' models: only then

    out = {}
    for entry in entries:
        topic, sep, text = entry.partition('=')
        try:
            if not sep or not topic.strip('/'):
                raise ValueError('no topic')
            frames = body_frames(from_ros_params(json.loads(text)), run_id)
            if frames is None:
                raise ValueError('its plant places no frames')
        except (ValueError, KeyError, TypeError) as exc:
            what = ' '.join(str(exc).split())[:120]
            raise ValueError(
                f'`tf_from` entries must be "state_topic=<scenario JSON>", got '
                f'{entry[:60]!r}...: {what}'
            ) from None
        out[topic] = frames
    return out
