"""The metadata records every ucm recording carries, whatever the mode.

``ucm_run``: scenario name, plant, mode, control period, seed of the random draws, the
command line; ``ucm_scenario``: the resolved scenario YAML (so a recording can be re-run).
Embedded runs hand them to `RunWriter`; ROS runs to the recorder's ``metadata_file``.
"""

from __future__ import annotations


def run_metadata(scenario, mode: str, control_period: float | None, command: str) -> dict:
    """``{record name: {key: str}}`` for one run."""
    return {
        'ucm_run': {
            'scenario': scenario.name,
            'plant': scenario.plant,
            'mode': mode,
            'control_period': 'continuous' if control_period is None else repr(control_period),
            'seed': 'none' if scenario.seed is None else str(scenario.seed),
            'command': command,
        },
        'ucm_scenario': {'yaml': scenario.to_yaml()},
    }
