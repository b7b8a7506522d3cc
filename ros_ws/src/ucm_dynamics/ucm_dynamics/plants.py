"""The plant registry: what the generic layers know about each plant, in one place.

Adding a plant is a folder in ``ucm_dynamics`` with a ``plant.py`` that defines ``SPEC``
(a `PlantSpec`) plus one line in `_ENTRIES` (docs/adding_a_plant.md). Everything generic
(scenarios, simulate, embedded runs, analysis, the CLI, the launcher, the node bases) asks
this module and never names a plant.

The views are pure functions of a scenario and arrays, used by BOTH the embedded run and
the ROS nodes, so that the two write the very same messages:

- plant views (the plant node publishes them): ``energies(scenario, t, q, v)``;
- controller views (the controller node publishes them with its control):
  ``wrenches(scenario, u)`` from the full generalised control vector ``u`` and
  ``diagnostics(scenario, t, q, v)`` (e.g. the constraint error).

The embedded run records many samples at once through the batched forms (`batch_law`,
`batch_energies`, `batch_state_effort`, `batch_wrenches`, `batch_diagnostics`): arrays of
k samples in, arrays with a leading axis of k out, row i bit for bit the per-sample view of
sample i. A plant gives a vectorised form in its `PlantSpec` (``energies_batch``, ...)
where the physics vectorises; otherwise the per-sample view is called sample by sample.
The law's batch form is its ``batch(t, q, v)`` method if it has one.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
import importlib
from pathlib import Path
from typing import Any

import numpy as np

#: plant name -> module whose ``SPEC`` is the plant's `PlantSpec` (one line per plant)
_ENTRIES: dict[str, str] = {
    'lattice': 'ucm_dynamics.lattice.plant',
    'gyros': 'ucm_dynamics.gyro.plant',
    'beam': 'ucm_dynamics.beam.plant',
}

#: (frames, forces (k, 3) [N], torques (k, 3) [N m]) of the actuated bodies
Wrenches = tuple[list[str], np.ndarray, np.ndarray]
#: diagnostic topic suffix -> (names, position-like values, velocity-like values)
Diagnostics = dict[str, tuple[list[str], np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class ControllerSpec:
    """A controller node of a plant.

    Attributes
    ----------
    node : str
        Node name (also the namespace of its diagnostic topics, ``/<node>/<suffix>``).
    module : str
        The ``python -m`` entry point of the node.
    diagnostics : tuple of str
        Suffixes of the diagnostic topics it publishes (``'constraint_error'``).
    """

    node: str
    module: str
    diagnostics: tuple[str, ...] = ()


def no_wrenches(scenario, u: np.ndarray) -> Wrenches:
    """The view of a plant without actuated bodies."""
    return [], np.zeros((0, 3)), np.zeros((0, 3))


def no_diagnostics(scenario, t: float, q: np.ndarray, v: np.ndarray) -> Diagnostics:
    return {}


def applied_force(scenario, u: np.ndarray) -> np.ndarray:
    """The state's effort when it is the generalised force itself."""
    return u


@dataclass(frozen=True)
class PlantSpec:
    """Everything the generic layers need of one plant.

    Attributes
    ----------
    name : str
        Registry name: the ``plant`` field, the topic prefix ``/<name>/...``, the plant
        node's name.
    fields : tuple of Field
        The full scenario schema (`ucm_dynamics.scenarios.schema.plant_schema`).
    build : callable
        ``build(data) -> Scenario`` from a resolved scenario mapping (one-line
        ScenarioError on bad input).
    node_module : str
        The plant node's ``python -m`` entry point.
    controllers : mapping
        ``control.law`` value -> `ControllerSpec` (a law not listed runs without one).
    energies : callable
        ``energies(scenario, t, q, v) -> {label: J}`` for ``/<plant>/energy``.
    state_effort : callable
        ``state_effort(scenario, u) -> effort``: what the state message's effort holds for
        the applied generalised force ``u`` (default ``u``; e.g. torques I_i u_i).
    wrenches : callable
        ``wrenches(scenario, u) -> (frames, forces, torques)`` for ``/<plant>/wrench``.
    diagnostics : callable
        ``diagnostics(scenario, t, q, v) -> {suffix: (names, position, velocity)}``.
    explicit : callable, optional
        ``explicit(scenario) -> data``: the scenario mapping with every drawn or sparse
        value written out (ROS parameters cannot hold maps or seeds to re-draw).
    fast_simulator : callable, optional
        ``fast(scenario, duration, record_period) -> segments or None``: a compiled
        continuous run at the record instants (None when it does not cover the scenario's
        law or integrator); segments: an iterator of objects with ``t, q, v`` (the record
        instants reached), ``t_now``, ``step`` [s] and ``nfev``, handed out as the run goes
        (bounded memory, Ctrl-C and progress between them), or one ``(t, q, v, nfev)``
        tuple of the whole run.
    metrics : callable, optional
        ``metrics(recording) -> dict`` of the plant's own numbers for ``ucm analyze``.
    summary_labels : tuple of (key, label)
        How `metrics` keys read in the summary, in order.
    json_keys : mapping
        ``metrics`` key (and ``peak_control``) -> its ``ucm analyze --json`` key, the unit
        as a suffix (``_s``, ``_J``, ``_m``, ``_rad``, ``_Nm``, ``_N``; ``_si``: the SI
        unit of each generalised coordinate or row). Names, counts and ratios keep theirs.
    plots : callable, optional
        ``plots(recording, directory) -> [Path]``: the plant's own PNG plots.
    exports : callable, optional
        ``exports(recording, stem) -> [Path]``: extra CSV files next to ``--csv``.
    outline : callable, optional
        ``outline(recording) -> (x label, y label, X (k, m), Y (k, m))``: the curve per
        sample that ``ucm analyze --animate`` draws (a displacement profile, a shape).
    monitor : callable, optional
        ``monitor(scenario) -> check``: a fresh ``check(t, q, v)`` per run, called at every
        recorded sample (embedded) and every tick (plant node); it raises a one-line error
        when the run has gone bad (unstable, non-finite) instead of recording nonsense.
    lyapunov_systems : callable, optional
        ``lyapunov_systems(scenario) -> [(label, model, q0, v0, variational)]``: the
        (sub)systems whose Lyapunov spectra ``ucm lyapunov`` computes; each model has
        ``accel`` and ``jacobian``, `variational` is its compiled variational system or None
        (`ucm_dynamics.lyapunov.spectrum`).
    markers : callable, optional
        ``markers(scenario, t, q, v, u) -> [ucm_dynamics.scene.Shape]``: the plant's 3-D
        picture for ``/<plant>/markers`` (``u``: the force applied over the interval
        ending at t).
    build_memory : callable, optional
        ``build_memory(data) -> (bytes, field, what)``: the memory that building the model
        of a resolved scenario mapping and starting its run will take, estimated from the
        model's sizes before anything is allocated; the field that sets it and what takes
        it (`ucm_dynamics.scenarios.build` refuses a scenario that would not fit).
    summary_fields : tuple of str
        The state arrays (``'position'``, ``'velocity'``, ``'effort'``) that `metrics`
        reads: the summary after a run loads only these (memory).
    energies_batch, state_effort_batch, wrenches_batch, diagnostics_batch : callable, optional
        Vectorised views over k samples (``t`` (k,), ``q, v, u`` (k, n)): energies
        ``-> {label: (k,)}``, effort ``-> (k, n)``, wrenches ``-> (frames, forces (k, f, 3),
        torques (k, f, 3))``, diagnostics ``-> {suffix: (names, (k, a), (k, b))}``; row i
        equal bit for bit to the per-sample view (None: the per-sample view, sample by
        sample; see `batch_energies`).
    """

    name: str
    fields: tuple  # of scenarios.schema.Field (that package imports this registry)
    build: Callable[[dict], Any]
    node_module: str
    energies: Callable[..., dict[str, float]]
    controllers: Mapping[str, ControllerSpec] = field(default_factory=dict)
    state_effort: Callable[..., np.ndarray] = applied_force
    wrenches: Callable[..., Wrenches] = no_wrenches
    diagnostics: Callable[..., Diagnostics] = no_diagnostics
    explicit: Callable[[Any], dict] | None = None
    fast_simulator: Callable | None = None
    metrics: Callable[[Any], dict] | None = None
    summary_labels: tuple[tuple[str, str], ...] = ()
    json_keys: Mapping[str, str] = field(default_factory=dict)
    plots: Callable[[Any, Path], list[Path]] | None = None
    exports: Callable[[Any, Path], list[Path]] | None = None
    outline: Callable[[Any], tuple] | None = None
    monitor: Callable[[Any], Callable] | None = None
    lyapunov_systems: Callable[[Any], list] | None = None
    markers: Callable[..., list] | None = None
    build_memory: Callable[[dict], tuple[int, str, str]] | None = None
    summary_fields: tuple[str, ...] = ('position', 'velocity', 'effort')
    energies_batch: Callable[..., dict[str, np.ndarray]] | None = None
    state_effort_batch: Callable[..., np.ndarray] | None = None
    wrenches_batch: Callable[..., Wrenches] | None = None
    diagnostics_batch: Callable[..., Diagnostics] | None = None

    def controller_for(self, data: Mapping) -> ControllerSpec | None:
        """The controller node of a resolved scenario mapping (None: uncontrolled)."""
        return self.controllers.get(data['control']['law'])


def batch_law(
    scenario, t: np.ndarray, q: np.ndarray, v: np.ndarray, energies: dict | None = None
) -> np.ndarray:
    """``scenario.law`` at k samples: ``t`` (k,), ``q, v`` (k, n) -> (k, n) [generalised
    force]; the law's ``batch`` method if it has one, else sample by sample. `energies`: the
    plant's batched energy view of these samples if already computed (``{label: (k,)}``,
    `batch_energies`), handed to a ``batch`` that takes it (an energy-shaping law reads
    H there instead of computing it again)."""
    law = scenario.law
    batch = getattr(law, 'batch', None)
    if batch is not None:
        answer = batch(t, q, v) if energies is None else batch(t, q, v, energies=energies)
        return np.asarray(answer, dtype=float).reshape(q.shape)
    out = np.empty(q.shape)
    for i in range(len(t)):
        out[i] = law(float(t[i]), q[i], v[i])
    return out


def batch_energies(scenario, t: np.ndarray, q: np.ndarray, v: np.ndarray, named=None):
    """The energy view at k samples: ``(labels, values (k, len(labels)))`` [J] (`named`:
    ``spec.energies_batch``'s answer if already computed)."""
    spec = scenario.spec
    if named is None and spec.energies_batch is not None:
        named = spec.energies_batch(scenario, t, q, v)
    if named is not None:
        values = np.empty((len(t), len(named)))
        for j, column in enumerate(named.values()):
            values[:, j] = column
        return list(named), values
    rows = [spec.energies(scenario, float(t[i]), q[i], v[i]) for i in range(len(t))]
    labels = list(rows[0]) if rows else []
    return labels, np.array([list(r.values()) for r in rows], dtype=float).reshape(
        len(t), len(labels)
    )


def batch_state_effort(scenario, u: np.ndarray) -> np.ndarray:
    """The state messages' effort for k applied forces ``u`` (k, n)."""
    spec = scenario.spec
    if spec.state_effort is applied_force:
        return u
    if spec.state_effort_batch is not None:
        return spec.state_effort_batch(scenario, u)
    return np.array([spec.state_effort(scenario, row) for row in u], dtype=float).reshape(
        u.shape[0], -1
    )


def batch_wrenches(scenario, u: np.ndarray) -> Wrenches:
    """The wrench view for k controls ``u`` (k, n): frames, forces and torques (k, f, 3)."""
    spec = scenario.spec
    if spec.wrenches_batch is not None:
        return spec.wrenches_batch(scenario, u)
    if spec.wrenches is no_wrenches:
        return [], np.zeros((u.shape[0], 0, 3)), np.zeros((u.shape[0], 0, 3))
    frames, forces, torques = [], [], []
    for row in u:
        frames, f, tq = spec.wrenches(scenario, row)
        forces.append(f)
        torques.append(tq)
    f = len(frames)
    return (
        frames,
        np.array(forces, dtype=float).reshape(u.shape[0], f, 3),
        np.array(torques, dtype=float).reshape(u.shape[0], f, 3),
    )


def batch_diagnostics(scenario, t: np.ndarray, q: np.ndarray, v: np.ndarray) -> Diagnostics:
    """The diagnostic view at k samples: ``{suffix: (names, (k, a), (k, b))}``."""
    spec = scenario.spec
    if spec.diagnostics_batch is not None:
        return spec.diagnostics_batch(scenario, t, q, v)
    if spec.diagnostics is no_diagnostics:
        return {}
    rows = [spec.diagnostics(scenario, float(t[i]), q[i], v[i]) for i in range(len(t))]
    if not rows:
        return {}
    return {
        suffix: (
            names,
            np.array([r[suffix][1] for r in rows], dtype=float).reshape(len(rows), -1),
            np.array([r[suffix][2] for r in rows], dtype=float).reshape(len(rows), -1),
        )
        for suffix, (names, _, _) in rows[0].items()
    }


def marker_frame(t: float, rate: float) -> int | None:
    """The 3-D frame index of sim time `t` [s] at `rate` frames/s (None: no markers).

    A sample at `t` publishes markers when its frame index is higher than the last one
    published (frames at floor(t * rate)); the plant node and the embedded run share it.
    """
    if rate <= 0:
        return None
    return int(np.floor(t * rate + 1e-9))


def drawn_samples(t: np.ndarray, rate: float, last_frame: int) -> tuple[np.ndarray, int]:
    """Which of the sample times `t` (k,) [s] publish markers, after frame `last_frame`
    was the last one drawn: ``(mask (k,), new last frame)`` (`marker_frame` per sample)."""
    t = np.asarray(t, dtype=float)
    if rate <= 0 or t.size == 0:
        return np.zeros(t.size, dtype=bool), last_frame
    frames = np.floor(t * rate + 1e-9).astype(np.int64)
    before = np.maximum.accumulate(np.concatenate(([last_frame], frames[:-1])))
    before = np.maximum(before, last_frame)
    return frames > before, max(last_frame, int(frames.max()))


def names() -> tuple[str, ...]:
    """The registered plant names."""
    return tuple(_ENTRIES)


_LOADED: dict[str, PlantSpec] = {}


def get(name: str) -> PlantSpec:
    """The `PlantSpec` of plant `name` (ValueError naming `plant` if unknown)."""
    if name not in _ENTRIES:
        raise ValueError(f'`plant` must be one of {", ".join(_ENTRIES)}; got {name!r}')
    if name not in _LOADED:
        spec = importlib.import_module(_ENTRIES[name]).SPEC
        if spec.name != name:
            raise RuntimeError(f'{_ENTRIES[name]}.SPEC is named {spec.name!r}, not {name!r}')
        _LOADED[name] = spec
    return _LOADED[name]
