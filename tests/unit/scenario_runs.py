"""A scenario run in this process with its samples kept, for the physics tests.

The run is `ucm_dynamics.simulate.simulate_scenario`, the call ``ucm run --mode embedded``
makes: the plant's build (step check included), its fast simulator or the generic
integrator, its run monitor. Overrides are the ``--set`` fields (``{'beam.clamp':
'partial'}``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ucm_dynamics import scenarios
from ucm_dynamics.scenarios import Scenario
from ucm_dynamics.simulate import simulate_scenario


@dataclass(frozen=True)
class Run:
    """The recorded samples of one run: t [s], q, v, u of shape (samples, n)."""

    scenario: Scenario
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    nfev: int

    @property
    def model(self):
        return self.scenario.model


def load(name: str, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """A built-in scenario with ``--set``-style overrides."""
    return scenarios.load(name, dict(overrides or {}))


def run(scenario: Scenario | str, overrides: Mapping[str, Any] | None = None) -> Run:
    """Run a scenario (or a built-in name with overrides) and keep every recorded sample."""
    if isinstance(scenario, str):
        scenario = load(scenario, overrides)
    elif overrides:
        raise ValueError('`overrides` go with a scenario name, not a built scenario')
    rows: list[tuple] = []

    def record(t, q, v, u):
        rows.append((t, np.array(q), np.array(v), np.array(u)))

    stats = simulate_scenario(scenario, recorder=record)
    t, q, v, u = (np.array(column) for column in zip(*rows, strict=True))
    return Run(scenario, t, q, v, u, stats.nfev)
