"""Sim time of the control ticks: the one definition the sim clock and embedded runs use.

Tick k of a run with period P is at ``t_k = k P``, computed in integer nanoseconds (the
sim clock's unit) so that the clock node, the plant node and the in-process sampled-data
run (`ucm_dynamics.simulate.simulate_sampled`) agree bit for bit. This module imports
nothing heavy: the sim clock needs only this of the dynamics.
"""

from __future__ import annotations


def period_ns(period: float) -> int:
    """A period [s] as integer nanoseconds (the sim clock's unit)."""
    return round(period * 1e9)


def tick_time(k: int, period_in_ns: int) -> float:
    """Sim time [s] of tick k; the one definition both the clock and embedded runs use."""
    return (k * period_in_ns) * 1e-9
