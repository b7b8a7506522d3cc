"""The plant registry: what the generic layers know about each plant, in one place.

A built-in plant is a folder in ``ucm_dynamics`` with a ``plant.py`` that defines ``SPEC``
(a `PlantSpec`) plus one line in `_ENTRIES`; a plant of another package registers its
``SPEC`` module under the entry-point group ``ucm.plants`` (docs/adding_a_plant.md).
Everything generic (scenarios, simulate, embedded runs, analysis, the CLI, the launcher, the
node bases) asks this module and never names a plant.

A plant declares its messages once, over a batch of samples (`ucm_dynamics.outputs.Outputs`:
the embedded run writes k samples at once, the nodes one), and what ``ucm analyze`` adds
for it (`ucm_dynamics.analysis.Analysis`). The law's batch form is `batch_law`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
import importlib
import importlib.metadata
from typing import Any

import numpy as np

from ucm_dynamics.analysis import Analysis
from ucm_dynamics.law import as_law
from ucm_dynamics.outputs import Outputs
from ucm_dynamics.reproduction import Reproduction

#: plant name -> module whose ``SPEC`` is the plant's `PlantSpec` (one line per plant)
_ENTRIES: dict[str, str] = {
    'lattice': 'ucm_dynamics.lattice.plant',
    'gyros': 'ucm_dynamics.gyro.plant',
    'beam': 'ucm_dynamics.beam.plant',
}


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
    outputs : Outputs
        The plant's messages besides the state, each over a batch of samples
        (`ucm_dynamics.outputs.Outputs`).
    controllers : mapping
        ``control.law`` value -> `ControllerSpec` (a law not listed runs without one).
    analysis : Analysis
        What ``ucm analyze`` and ``ucm lyapunov`` add for the plant
        (`ucm_dynamics.analysis.Analysis`).
    explicit : callable, optional
        ``explicit(scenario) -> data``: the scenario mapping with every drawn or sparse
        value written out (ROS parameters cannot hold maps or seeds to re-draw).
    build_memory : callable, optional
        ``build_memory(data) -> (bytes, field, what)``: the memory that building the model
        of a resolved scenario mapping and starting its run will take, estimated from the
        model's sizes before anything is allocated; the field that sets it and what takes
        it (`ucm_dynamics.scenarios.build` refuses a scenario that would not fit).
    reproduction : Reproduction, optional
        The plant's part of ``ucm reproduce`` (its examples, rows, probes, figures and
        report section: `ucm_dynamics.reproduction.Reproduction`). None: it has none.
    """

    name: str
    fields: tuple  # of scenarios.schema.Field (that package imports this registry)
    build: Callable[[dict], Any]
    node_module: str
    outputs: Outputs
    controllers: Mapping[str, ControllerSpec] = field(default_factory=dict)
    analysis: Analysis = field(default_factory=Analysis)
    explicit: Callable[[Any], dict] | None = None
    build_memory: Callable[[dict], tuple[int, str, str]] | None = None
    reproduction: Reproduction | None = None

    def controller_for(self, data: Mapping) -> ControllerSpec | None:
        """The controller node of a resolved scenario mapping (None: uncontrolled)."""
        return self.controllers.get(data['control']['law'])


def batch_law(
    scenario, t: np.ndarray, q: np.ndarray, v: np.ndarray, energies: dict | None = None
) -> np.ndarray:
    """``scenario.law`` at k samples: ``t`` (k,), ``q, v`` (k, n) -> (k, n) [generalised
    force] (`ucm_dynamics.law.Law.batch`). `energies`: the plant's energy output of these
    samples if already computed (``{label: (k,)}``, `Outputs.energies`), for a law that
    reads H there instead of computing it again."""
    answer = as_law(scenario.law).batch(t, q, v, energies)
    return np.asarray(answer, dtype=float).reshape(q.shape)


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


#: the entry-point group through which other packages register plants
ENTRY_POINT_GROUP = 'ucm.plants'


class PlantPackageError(ValueError):
    """A plant package that cannot be loaded (one line naming the package)."""


def _entries() -> dict[str, str]:
    """Plant name -> module of its ``SPEC``: the built-in plants, then every installed
    package's ``ucm.plants`` entry points (`package_entries`)."""
    return {**_ENTRIES, **package_entries()}


def package_entries() -> dict[str, str]:
    """Plant name -> module of its ``SPEC`` of the installed packages' ``ucm.plants``
    entry points (``name = package.module``; a built-in name cannot be taken)."""
    entries: dict[str, str] = {}
    for point in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        if point.name not in _ENTRIES and point.name not in entries:
            entries[point.name] = point.value
    return entries


def names() -> tuple[str, ...]:
    """The registered plant names (built-in first)."""
    return tuple(_entries())


_LOADED: dict[str, PlantSpec] = {}


def get(name: str) -> PlantSpec:
    """The `PlantSpec` of plant `name` (ValueError naming `plant` if unknown;
    `PlantPackageError` naming the package if its module does not load or holds no
    `PlantSpec` of that name)."""
    if name in _LOADED:
        return _LOADED[name]
    entries = _entries()
    if name not in entries:
        raise ValueError(f'`plant` must be one of {", ".join(entries)}; got {name!r}')
    module = entries[name]
    try:
        spec = importlib.import_module(module).SPEC
    except Exception as exc:  # a broken plant package must not take the others down
        reason = ' '.join(str(exc).split()) or type(exc).__name__
        raise PlantPackageError(
            f'plant {name!r} (package {module.split(".")[0]}, module {module}) does not load: '
            f'{type(exc).__name__}: {reason}'
        ) from None
    if not isinstance(spec, PlantSpec) or spec.name != name:
        raise PlantPackageError(
            f'plant {name!r} (module {module}): SPEC must be a PlantSpec named {name!r}'
        )
    _LOADED[name] = spec
    return spec
