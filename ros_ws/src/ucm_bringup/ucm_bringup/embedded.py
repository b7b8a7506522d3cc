"""The ``embedded`` mode: simulate a scenario in this process and record it to MCAP.

No ROS graph: the control law runs inside the integrator (continuous) or at every tick
of a sample-and-hold period, via `ucm_dynamics.simulate.simulate_scenario`. The recording
holds the topics a ROS run records, written from the same view functions the nodes call
(the plant's registry entry), at the record period, stamped in sim time:
``/clock``, ``/<plant>/state`` and ``/<plant>/energy`` (the plant's), and with a controller
``/<plant>/control``, ``/<plant>/wrench`` and ``/<controller>/<diagnostic>`` (its). Every
JointState carries the run id in ``header.frame_id``, as in a ROS run (docs/messages.md).

Reliability (docs/reliability.md): `check_embedded` refuses, before anything is written, a
run whose recording could not be faithful (record period longer than the run) and
`estimate` says what it will cost; the samples stream to the file as the integration goes
(memory independent of the duration); Ctrl-C or SIGTERM stop it within a fraction of a
second (the compiled integrator hands control back every few 0.1 s) and the file is
finalised; the run holds ``out`` while it writes it (`ucm_bringup.output_path.lease_output`:
a second run onto it is refused), the recording is written next to ``out`` and replaces it
only if it holds a state and, when ``out`` held an earlier file, only if the run ended as
asked (else it is kept beside it, `ucm_bringup.output_path.aside_path`).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
import contextlib
from dataclasses import dataclass
import os
from pathlib import Path
import signal
import threading

import numpy as np

from ucm_bringup import output_path
from ucm_bringup.launch import state_message_bytes
from ucm_bringup.live import LiveTee
from ucm_bringup.mcap_writer import RunWriter
from ucm_bringup.run_metadata import new_run_id, run_metadata
from ucm_dynamics import plants
from ucm_dynamics.integrators import record_times
from ucm_dynamics.outputs import energy_table
from ucm_dynamics.simulate import Recorder, simulate_scenario
from ucm_msgs_py import markers, topics

#: zstd level of an embedded recording: float64 states hardly compress (Ex. 1: ratio 2.30 at
#: level 1, 2.24 at -1, 2.21 at -5) and the fast levels are 2-4x quicker (149, 269, 596 MB/s
#: on a slice of Ex. 1's recording); at level 1 compression was the largest single cost of
#: recording a 500 s Ex. 1 (docs/messages.md)
ZSTD_LEVEL = -5


#: samples encoded per `SampleWriter.write_block` call at most (larger segments are split):
#: a few MB of rows per topic for a 101-coordinate state
BLOCK = 2048
#: and at most this many bytes of one state array per call, so a block's encodings stay
#: bounded for any state size (5 000 masses: 209 samples)
BLOCK_BYTES = 8 << 20
#: glibc's mmap threshold for the run (M_MMAP_THRESHOLD = -3 in mallopt)
_M_MMAP_THRESHOLD, MMAP_THRESHOLD = -3, 1 << 20


def _fixed_mmap_threshold() -> None:
    """Serve allocations >= 1 MiB (a block's encodings) from mmap for the whole run.

    glibc raises its mmap threshold after the first large free and then serves such blocks
    from the heap, whose fragmentation grows the peak RSS with the number of blocks (5 000
    masses, 600 vs 1 800 samples: 340 vs 365 MB; with a fixed threshold 330 and 330 MB).
    Without glibc this is a no-op.
    """
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library('c')
    try:
        libc = ctypes.CDLL(name) if name else None
        if libc is not None and hasattr(libc, 'mallopt'):
            libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)
    except OSError:
        pass


class RunInterrupted(SystemExit):
    """SIGINT or SIGTERM ended an embedded run (`SignalGuard`); exit code 128 + signum."""

    def __init__(self, signum: int):
        super().__init__(128 + signum)
        self.signum = signum


class SignalGuard:
    """While active, SIGINT and SIGTERM raise `RunInterrupted` in the main thread, so that
    the ``with`` of the run's `RunWriter` finalises its file, but never inside a call that is
    changing that file (`RunWriter.writing`, in any thread): a signal landing in one waits
    for the run's next `raise_pending`, which it calls after each write (and `BlockThread`
    after each block). The previous handlers come back on exit.

    Enter it before the writer, so that a signal during `RunWriter.close` waits too::

        with SignalGuard(writer) as signals, writer:
            ...  # writes, each followed by signals.raise_pending()
        signals.raise_pending()  # a signal during close
    """

    def __init__(self, writer: RunWriter, signums=(signal.SIGINT, signal.SIGTERM)) -> None:
        self._writer = writer
        self._signums = tuple(signums)
        self._old: dict[int, object] = {}
        self._pending: int | None = None

    def __enter__(self) -> SignalGuard:
        # handlers live in the main thread; a run in another (a `ucm sweep` point on a
        # dask worker) leaves the signals to the thread's owner
        if threading.current_thread() is threading.main_thread():
            for signum in self._signums:
                self._old[signum] = signal.signal(signum, self._on_signal)
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        for signum, old in self._old.items():
            signal.signal(signum, old)
        self._old.clear()

    def _on_signal(self, signum: int, frame) -> None:
        self._pending = signum
        if not self._writer.writing:
            self.raise_pending()

    def raise_pending(self) -> None:
        """Raise `RunInterrupted` for a signal that arrived during a write, in the main
        thread only (a worker's write leaves it to the main thread's next call)."""
        if self._pending is not None and threading.current_thread() is threading.main_thread():
            signum, self._pending = self._pending, None
            raise RunInterrupted(signum)


class BlockThread:
    """Writes a compiled run's segments in a worker thread while the kernel integrates the
    next one (the kernels release the GIL; so do numpy's array loops and the compressor).

    One block in flight at most: `submit` first waits for the previous one, so memory is
    bounded, the blocks reach the file in order (its bytes do not depend on the timing),
    and a write error surfaces at the next block. A signal that `signals` deferred while the
    worker was writing is raised here, in the main thread, so the ``with`` of the writer
    finalises the file as it does without the thread.
    """

    def __init__(self, write_block: Callable, signals: SignalGuard) -> None:
        self._write_block = write_block
        self._signals = signals
        self._pool = ThreadPoolExecutor(1, thread_name_prefix='ucm-record')
        self._job: Future | None = None

    def submit(self, t: np.ndarray, q: np.ndarray, v: np.ndarray, drawn: np.ndarray) -> None:
        """Write ``write_block(t, q, v, None, drawn)`` in the worker. The arrays are copied:
        a segment's states are a view of the integrator's buffer, reused by the next."""
        self.wait()
        self._job = self._pool.submit(
            self._write_block, np.array(t), np.array(q), np.array(v), None, drawn
        )

    def wait(self) -> None:
        """Until the block in flight is in the file; re-raises its error, or the signal."""
        job, self._job = self._job, None
        if job is not None:
            job.result()
        self._signals.raise_pending()

    def close(self, draining: bool = False) -> None:
        """Wait for the block in flight and stop the worker. `draining`: the run is ending
        on an error of its own, which the block's error (if any) must not replace."""
        try:
            if draining:
                job, self._job = self._job, None
                if job is not None:
                    job.exception()  # the block is written (or failed); the run's error wins
            else:
                self.wait()
        finally:
            self._pool.shutdown()


def sample_messages(
    scenario,
    t: float,
    q: np.ndarray,
    v: np.ndarray,
    u: np.ndarray,
    with_markers: bool = False,
    run_id: str = '',
):
    """``[(topic, message)]`` of one sample, as the graph's nodes publish them.

    ``u`` is the force applied over the interval that ends at ``t`` (the state's effort);
    the controller's messages carry its answer to this state, ``u_k = law(t, q, v)``;
    ``with_markers`` adds the plant's 3-D picture (the caller keeps the frame rate);
    ``run_id`` goes to ``header.frame_id`` of every JointState.
    """
    from ucm_msgs_py import codecs  # the ROS message types: only this reference path

    plant, ns, out = scenario.plant, round(t * 1e9), scenario.spec.outputs
    one = (np.array([t]), q[None], v[None])  # a batch of one sample
    effort = out.state_effort(scenario, u[None])[0]
    messages = [
        (topics.CLOCK, codecs.clock_msg(ns)),
        (topics.state_topic(plant), codecs.state_msg(scenario.names, q, v, effort, ns, run_id)),
    ]
    controller = scenario.controller
    if controller is not None:
        answer = np.asarray(scenario.law(t, q, v), dtype=float)
        control = codecs.control_msg(
            scenario.actuated_names, answer[scenario.actuated], ns, run_id
        )
        messages.append((topics.control_topic(plant), control))
        frames, forces, torques = out.wrenches(scenario, answer[None])
        messages += [
            (topics.wrench_topic(plant), m)
            for m in codecs.wrench_msgs(frames, forces[0], torques[0], ns, run_id)
        ]
        for suffix, (names, pos, vel) in out.diagnostics(scenario, *one).items():
            topic = topics.diagnostic_topic(controller.node, suffix)
            messages.append((topic, codecs.named_values_msg(ns, names, pos[0], vel[0], run_id)))
    labels, values = energy_table(out.energies(scenario, *one))
    energy = codecs.energy_msg(ns, dict(zip(labels, values[0], strict=True)), run_id)
    messages.append((topics.energy_topic(plant), energy))
    if with_markers and out.markers is not None:
        shapes = out.markers(scenario, t, q, v, u)
        messages.append((topics.markers_topic(plant), markers.marker_array(shapes, ns, run_id)))
    return messages


class SampleWriter:
    """`sample_messages` written straight from arrays as CDR (`ucm_msgs_py.cdr`, the same
    bytes rclpy's ``serialize_message`` gives): one encoder per topic, its names, frame id
    and CDR prefix fixed for the run, channels registered once.

    The plant's outputs (`ucm_dynamics.outputs.Outputs`) give the messages over a batch of
    samples. `write` records one sample, a batch of one as the nodes do (the sample-and-hold
    runs); `write_block` records k samples at once (the law through
    `ucm_dynamics.plants.batch_law`, evaluated once per sample for control, wrench and state
    effort), encoded as ``(k, size)`` rows and written as one block
    (`RunWriter.write_ticks`); the markers of the drawn samples go through
    `ucm_msgs_py.markers.encode_marker_array` (CDR, no rclpy). Both write the very messages
    of `sample_messages` (tests/unit/test_embedded_encoding.py).
    """

    def __init__(self, scenario, writer: RunWriter, run_id: str) -> None:
        from ucm_bringup import frames
        from ucm_msgs_py import cdr
        from ucm_msgs_py.run_encoders import ControllerEncoders, PlantEncoders

        self.cdr, self.scenario, self.writer, self.run_id = cdr, scenario, writer, run_id
        plant = scenario.plant
        self.clock = writer.register(topics.CLOCK, cdr.CLOCK)
        self.state = writer.register(topics.state_topic(plant), cdr.JOINT_STATE)
        self.energy = writer.register(topics.energy_topic(plant), cdr.JOINT_STATE)
        self.plant_enc = PlantEncoders(scenario.names, run_id)  # what the plant node sends
        self.controller = scenario.controller
        if self.controller is not None:
            self.control = writer.register(topics.control_topic(plant), cdr.JOINT_STATE)
            self.wrench = writer.register(topics.wrench_topic(plant), cdr.WRENCH_STAMPED)
            self.controller_enc = ControllerEncoders(scenario.actuated_names, run_id)
            self.diagnostic = {}
        self.marker_channel = None  # registered with the first frame
        self.outputs = scenario.spec.outputs
        self.tf_frames = frames.body_frames(scenario, run_id)  # /tf, as the recorder writes it
        self.tf = frames.register(writer) if self.tf_frames is not None else None

    def _markers_channel(self) -> int:
        if self.marker_channel is None:
            topic = topics.markers_topic(self.scenario.plant)
            self.marker_channel = self.writer.register(topic, topics.MARKERS_TYPE)
        return self.marker_channel

    def _marker_bytes(self, t: float, q, v, u, ns: int) -> bytes:
        shapes = self.outputs.markers(self.scenario, t, q, v, u)
        return markers.encode_marker_array(shapes, ns, self.run_id)

    def _write_markers(self, t: float, q, v, u, ns: int) -> None:
        channel = self._markers_channel()
        self.writer.write_raw(channel, self._marker_bytes(t, q, v, u, ns), ns)

    def _diagnostic(self, suffix: str) -> int:
        if suffix not in self.diagnostic:
            topic = topics.diagnostic_topic(self.controller.node, suffix)
            self.diagnostic[suffix] = self.writer.register(topic, self.cdr.JOINT_STATE)
        return self.diagnostic[suffix]

    def write(self, t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray, drawn: bool) -> None:
        """One sample: ``u`` the force applied over the interval ending at ``t``; `drawn`:
        write the markers too."""
        sc, out, w, ns, cdr = self.scenario, self.outputs, self.writer, round(t * 1e9), self.cdr
        one = (np.array([t]), q[None], v[None])  # a batch of one sample, as in the nodes
        w.write_raw(self.clock, cdr.encode_clock(ns), ns)
        pe = self.plant_enc
        w.write_raw(self.state, pe.state(ns, q, v, out.state_effort(sc, u[None])[0]), ns)
        if self.tf_frames is not None:
            w.write_raw(self.tf, self.tf_frames.rows(np.array([ns]), q[None])[0].tobytes(), ns)
        if self.controller is not None:
            ce = self.controller_enc
            answer = np.asarray(sc.law(t, q, v), dtype=float)
            w.write_raw(self.control, ce.control(ns, answer[sc.actuated]), ns)
            frames, forces, torques = out.wrenches(sc, answer[None])
            for data in ce.wrenches(ns, frames, forces[0], torques[0]):
                w.write_raw(self.wrench, data, ns)
            for suffix, (names, pos, vel) in out.diagnostics(sc, *one).items():
                data = ce.diagnostic(ns, names, pos[0], vel[0])
                w.write_raw(self._diagnostic(suffix), data, ns)
        labels, values = energy_table(out.energies(sc, *one))
        w.write_raw(self.energy, pe.energy(ns, labels, values[0]), ns)
        if drawn and out.markers is not None:
            self._write_markers(t, q, v, u, ns)

    def write_block(
        self,
        t: np.ndarray,
        q: np.ndarray,
        v: np.ndarray,
        u: np.ndarray | None = None,
        drawn: np.ndarray | None = None,
    ) -> None:
        """k samples at once, the same messages as k calls of `write`.

        Parameters
        ----------
        t : ndarray, shape (k,)
            Sample times [s].
        q, v : ndarray, shape (k, n)
        u : ndarray, shape (k, n), optional
            Force applied over the interval ending at each sample; None: the law's answer
            at the sample (a continuous run), evaluated once for effort and control.
        drawn : ndarray of bool, shape (k,), optional
            Samples that also publish markers (`ucm_dynamics.plants.drawn_samples`).
        """
        sc, out, cdr = self.scenario, self.outputs, self.cdr
        t = np.asarray(t, dtype=float)
        k = t.size
        if k == 0:
            return
        rows = max(1, min(BLOCK, BLOCK_BYTES // (8 * max(1, np.shape(q)[-1]))))
        if k > rows:  # bounded memory whatever the segment (a whole run at once, too)
            for a in range(0, k, rows):
                b = min(k, a + rows)
                self.write_block(t[a:b], q[a:b], v[a:b], None if u is None else u[a:b],
                                 None if drawn is None else drawn[a:b])  # fmt: skip
            return
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        ns = np.round(t * 1e9).astype(np.int64)  # round half to even, as round()
        answers = None
        # the plant's energy output, computed once: its own message and the control's (a
        # law may read its H there, `Law.batch`)
        named = out.energies(sc, t, q, v)
        if self.controller is not None or u is None:
            answers = plants.batch_law(sc, t, q, v, named)
        if u is None:
            u = answers
        parts = [
            (self.clock, cdr.encode_clock_batch(ns)),
            (self.state, self.plant_enc.state_encoder.encode_batch(
                ns, q, v, out.state_effort(sc, u))),
        ]  # fmt: skip
        if self.tf_frames is not None:
            parts.append((self.tf, self.tf_frames.rows(ns, q)))
        if self.controller is not None:
            ce = self.controller_enc
            effort = answers[:, sc.actuated]
            parts.append((self.control, ce.control_encoder.encode_batch(ns, None, None, effort)))
            frames, forces, torques = out.wrenches(sc, answers)
            wrench_rows = ce.wrench_encoder(frames).encode_batch(ns, forces, torques)
            parts += [(self.wrench, rows) for rows in wrench_rows]
            for suffix, (names, pos, vel) in out.diagnostics(sc, t, q, v).items():
                parts.append(
                    (self._diagnostic(suffix), ce.named(names).encode_batch(ns, pos, vel))
                )
        labels, values = energy_table(named)
        parts.append((self.energy, self.plant_enc.named(labels).encode_batch(ns, values)))
        after = []  # a drawn sample's markers follow its messages, as in `write`
        if drawn is not None and out.markers is not None:
            channel = self._markers_channel()
            for i in np.flatnonzero(drawn):
                data = self._marker_bytes(float(t[i]), q[i], v[i], u[i], int(ns[i]))
                after.append((int(i), channel, data))
        self.writer.write_ticks(ns, parts, after=after)


def check_embedded(scenario, duration: float, control_period: float | None) -> None:
    """Refuse (one-line ValueError) an embedded run whose recording could not be faithful.

    A record period longer than the run records only its two ends, and every summary
    number (onset, peak force) would come from those two samples (lockstep refuses the
    same input: the tick period must fit in the duration).
    """
    period = scenario.record_period
    if period > duration:
        raise ValueError(
            f'`run.record_period` ({period:g} s) must not exceed the duration ({duration:g} s): '
            'the recording would hold only the two ends of the run'
        )
    if control_period is not None and control_period > duration:
        raise ValueError(
            f'`run.control_period` ({control_period:g} s) must not exceed the duration '
            f'({duration:g} s)'
        )


@dataclass(frozen=True)
class Estimate:
    """What an embedded run will cost, before it starts (`estimate`)."""

    samples: int  #: recorded instants
    disk_bytes: int  #: upper bound of the recording (uncompressed messages)
    memory_bytes: int  #: peak working set of this process, roughly


def estimate(scenario, duration: float) -> Estimate:
    """Recording size and memory of an embedded run of `scenario` over `duration` [s].

    Disk: every record instant writes a state, an energy, a control and a clock message
    (zstd shrinks them, typically 2-4x; the bound is uncompressed). Memory: the samples
    stream to the file, so it does not grow with the duration: the interpreter and its
    libraries (~300 MB), the compiled integrator's state and record buffer (<= 32 MiB + 20
    state vectors), and a few messages in flight.
    """
    samples = record_times(0.0, float(duration), scenario.record_period).size
    state = state_message_bytes(scenario)
    per_sample = 2 * state + 512 + 64 * max(1, scenario.actuated.size)
    n = scenario.q0.size
    memory = 300 * 2**20 + min(32 * 2**20, 16 * n * 2000) + 20 * 16 * n + 8 * state
    return Estimate(samples, samples * per_sample, memory)


def run_embedded(
    scenario,
    out: str | os.PathLike,
    *,
    duration: float | None = None,
    control_period: float | None = None,
    command: str = '',
    progress: Callable[[float], None] | None = None,
    on_step: Callable[[float, float], None] | None = None,
    run_id: str | None = None,
    live: str | None = None,
) -> Path:
    """Simulate ``scenario`` in-process and write ``out`` (finalised even on Ctrl-C).

    Parameters
    ----------
    duration : float, optional
        Sim time [s]; default the scenario's ``run.duration``.
    control_period : float, optional
        Sample-and-hold period [s]; default the scenario's (None = continuous law).
    progress, on_step : callable, optional
        ``progress(t)`` at every record instant; ``on_step(t, h)``: the integrator's time
        and last step size [s] (continuous runs), every step or every few 0.1 s.
    run_id : str, optional
        Written to ``header.frame_id`` and the ``ucm_run`` metadata (default: a new one).
    live : str, optional
        ``'[HOST:]PORT'``: serve every recorded message as it is written over the Foxglove
        WebSocket protocol (`ucm_bringup.live.LiveTee`, docs/live.md), until the file is
        finalised.

    Returns
    -------
    Path
        `out`, if the run recorded at least one state (an existing `out` is replaced only
        then: the recording goes to ``<stem>.<run id>.mcap`` first,
        `ucm_bringup.output_path.recording_path`; a new `out` streams into ``out.part``).
        A run that stops early (an error, a signal) and would replace an existing `out`
        leaves it as it was and keeps its recording beside it,
        `ucm_bringup.output_path.aside_path` ``(out, run_id, 'failed')`` (or
        ``'interrupted'``).

    Raises
    ------
    ValueError
        `check_embedded`; another ucm run writes `out`.
    """
    duration = scenario.duration if duration is None else float(duration)
    if control_period is None:
        control_period = scenario.control_period
    check_embedded(scenario, duration, control_period)
    run_id = run_id or new_run_id()
    out = Path(out)
    with output_path.lease_output(out, f'pid {os.getpid()}, run {run_id}'):
        _fixed_mmap_threshold()
        served = LiveTee(live, f'ucm {run_id}') if live else contextlib.nullcontext()
        with served as tee:
            return _run_embedded(
                scenario, out, duration, control_period, command, progress, on_step, run_id, tee
            )


def _run_embedded(
    scenario, out, duration, control_period, command, progress, on_step, run_id, tee=None
):
    """`run_embedded` once `out` is held (`tee`: `RunWriter`'s)."""
    replacing = out.exists()
    # A new file streams into out.part (RunWriter) and is renamed at the end; an existing
    # one is replaced only at the end, by a recording made next to it.
    written = output_path.recording_path(out, run_id) if replacing else out
    meta = run_metadata(scenario, 'embedded', control_period, command, run_id)
    state_topic = topics.state_topic(scenario.plant)
    writer = RunWriter(written, meta, compression_level=ZSTD_LEVEL, tee=tee)
    outcome = 'failed'  # until the run has reached its duration
    try:
        with SignalGuard(writer) as signals, writer:
            rate = scenario.data['run']['marker_rate']
            last_frame = [-1]

            samples = SampleWriter(scenario, writer, run_id)

            def record(t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> None:
                frame = plants.marker_frame(t, rate)
                drawn = frame is not None and frame > last_frame[0]
                if drawn:
                    last_frame[0] = frame
                samples.write(t, q, v, u, drawn)
                signals.raise_pending()

            blocks = BlockThread(samples.write_block, signals)

            def record_block(t: np.ndarray, q: np.ndarray, v: np.ndarray) -> None:
                drawn, last_frame[0] = plants.drawn_samples(t, rate, last_frame[0])
                blocks.submit(t, q, v, drawn)

            recorder = Recorder(record, record_block)  # a compiled run's segments, as blocks
            try:
                simulate_scenario(scenario, duration, control_period, recorder, progress, on_step)
            except BaseException:
                blocks.close(draining=True)
                raise
            blocks.close()
        signals.raise_pending()  # a signal that landed while the file was being finalised
        outcome = ''
    except RunInterrupted:
        outcome = 'interrupted'
        raise
    finally:
        if written.exists():
            if writer.counts.get(state_topic, 0) == 0:
                written.unlink()
            elif written != out:
                os.replace(written, output_path.final_path(out, run_id, replacing, outcome))
    return out
