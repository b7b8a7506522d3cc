"""The metadata records every ucm recording carries, whatever the mode, and the run id.

``ucm_run``: scenario name, plant, mode, control period, seed of the random draws, the
command line, the run id (docs/messages.md, "Run id"); ``ucm_scenario``: the resolved
scenario YAML (so a recording can be re-run). Embedded runs hand them to `RunWriter`; ROS
runs to the recorder's ``metadata_file``.
"""

from __future__ import annotations

import secrets


def new_run_id() -> str:
    """A fresh run id, ``'ucm-'`` + 12 hex digits (48 random bits): written to
    ``header.frame_id`` of every JointState of the run and required of what nodes receive."""
    return f'ucm-{secrets.token_hex(6)}'


def run_metadata(
    scenario, mode: str, control_period: float | None, command: str, run_id: str = ''
) -> dict:
    """``{record name: {key: str}}`` for one run."""
    return {
        'ucm_run': {
            'scenario': scenario.name,
            'plant': scenario.plant,
            'mode': mode,
            'control_period': 'continuous' if control_period is None else repr(control_period),
            'seed': 'none' if scenario.seed is None else str(scenario.seed),
            'command': command,
            'run_id': run_id,
        },
        'ucm_scenario': {'yaml': scenario.to_yaml()},
    }
