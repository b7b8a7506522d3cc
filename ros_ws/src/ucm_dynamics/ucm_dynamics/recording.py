"""A recorded run as arrays (ROS-free): what ``ucm analyze`` and the plants' metrics read.

`ucm_bringup.analysis` fills it from an MCAP; the plants' ``metrics``/``plots`` (their
registry entries) take it as it is, so that they need no ROS and no file format.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Series:
    """A named JointState-like diagnostic: stamps [s], names, position/velocity columns."""

    t: np.ndarray  # (k,)
    names: list[str]
    position: np.ndarray  # (k, m)
    velocity: np.ndarray  # (k, m)


@dataclass(frozen=True)
class Recording:
    """The arrays of one recorded plant run.

    ``effort`` is the control applied over the interval that ends at ``t``; ``control`` the
    controller's answers (``u_k`` on the actuated coordinates) at ``control_t``;
    ``diagnostics`` maps a topic suffix (``constraint_error``) to its `Series`.
    """

    plant: str
    metadata: dict
    names: list[str]
    t: np.ndarray  # state stamps [s], shape (k,)
    q: np.ndarray  # (k, n)
    v: np.ndarray  # (k, n)
    effort: np.ndarray  # (k, n)
    energy_t: np.ndarray
    energy: dict[str, np.ndarray]
    control_t: np.ndarray
    control: np.ndarray  # (kc, k_actuated)
    control_names: list[str]
    diagnostics: dict[str, Series] = field(default_factory=dict)

    @property
    def title(self) -> str:
        """The scenario name (for plot titles)."""
        return self.metadata.get('ucm_run', {}).get('scenario', self.plant)

    def scenario(self):
        """The scenario the recording was made from (its ``ucm_scenario`` metadata)."""
        from ucm_dynamics import scenarios

        text = self.metadata.get('ucm_scenario', {}).get('yaml')
        if not text:
            raise ValueError('`RUN.mcap` carries no ucm_scenario metadata (not a ucm recording)')
        return scenarios.build(
            scenarios.resolve(scenarios.parse_yaml(text, 'the ucm_scenario metadata'))
        )
