"""The beam as the solvers see it: `BeamModel`, the physics (`ucm_dynamics.beam.physics
.BeamPhysics`, spec §1–§10) with its `ucm_dynamics.system.System` capabilities.

The capabilities call into the modules built on the physics, which import this one never:

- ``implicit_system()``: the split-tangent implicit system (`beam.implicit.BeamSystem`);
- ``continuous_run(...)``: a continuous ``generalized_alpha`` run
  (`beam.implicit.continuous_segments`);
- ``run_check(...)``: the instability guard of one run (`beam.control.InstabilityGuard`,
  spec §15).

They import lazily: importing the beam loads neither numba nor the implicit solver.
"""

from __future__ import annotations

from ucm_dynamics.beam.physics import BeamParams, BeamPhysics

__all__ = ['BeamModel', 'BeamParams']


class BeamModel(BeamPhysics):
    """The beam's `System`: `BeamPhysics` and its capabilities. Build with `from_params`."""

    def implicit_system(self):
        """`ucm_dynamics.beam.implicit.BeamSystem.of` this model (split tangent)."""
        from ucm_dynamics.beam.implicit import BeamSystem

        return BeamSystem.of(self)

    def continuous_run(self, law, q0, v0, duration, config, record_period):
        """A continuous ``generalized_alpha`` run (`beam.implicit.continuous_segments`);
        None for the other methods (the generic solver)."""
        from ucm_dynamics.integrators import IMPLICIT_METHODS

        if config.method not in IMPLICIT_METHODS:
            return None
        from ucm_dynamics.beam.implicit import continuous_segments

        return continuous_segments(self, law, q0, v0, duration, config, record_period)

    def run_check(self, config, record_period, control_period):
        """A fresh instability guard for one run (spec §15: non-finite state, a node out of
        reach, an energy jump; the error names the time, the step and the estimated limit)."""
        from ucm_dynamics.beam.control import InstabilityGuard

        return InstabilityGuard(self, config.dt, config.method, record_period=record_period,
                                control_period=control_period)  # fmt: skip
