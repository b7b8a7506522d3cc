"""The interface of a control law: what a solver may ask of any law.

A law is ``u = law(t, q, v)``: the generalised force on the system's coordinates [the
plant's force units] at time ``t`` [s] and state ``(q, q')``, shape (n,) (`System.accel`
applies it as ``M⁻¹ (F + u)``). Its capabilities are attributes of this base class, with
defaults, so no caller probes for them:

- ``is_zero``: True for a law that never acts (``u ≡ 0``); a solver then runs the
  uncontrolled system (a compiled run, where the system has one);
- ``closed_loop_accel(t, q, v) -> q''`` [coordinate units/s²]: the closed-loop acceleration
  in one call, for a law that computes it along with its force (one elastic force per
  stage instead of two); None: ``system.accel(t, q, v, law(t, q, v))``;
- ``continuous_run(q0, v0, duration, config, record_period) -> Iterator[Segment] | None``:
  the closed loop from t = 0 compiled by the law with its plant (a written objective's),
  for a system without a compiled run of that law; None: none;
- ``batch(t, q, v, energies=None) -> u`` (k, n): the law at k samples ``t`` (k,), ``q, v``
  (k, n), row i bit for bit ``law(t[i], q[i], v[i])``; ``energies`` is the plant's energy
  output of these samples (``{label: (k,)}``, `ucm_dynamics.outputs.Outputs.energies`) for
  a law that reads its H there instead of computing it again. Default: sample by sample.

A plain function ``f(t, q, v)`` is a law too: `as_law` wraps it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ucm_dynamics.system import Segment


class Law:
    """Base of the control laws (see the module docstring for the capabilities)."""

    is_zero: bool = False
    closed_loop_accel: Callable[[float, np.ndarray, np.ndarray], np.ndarray] | None = None
    continuous_run: Callable[..., Iterator[Segment]] | None = None

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        raise NotImplementedError(f'{type(self).__name__} must define __call__(t, q, v)')

    def batch(
        self, t: np.ndarray, q: np.ndarray, v: np.ndarray, energies: dict | None = None
    ) -> np.ndarray:
        """The law at k samples (k, n), sample by sample (`energies` unused)."""
        out = np.empty(np.shape(q))
        for i in range(len(t)):
            out[i] = self(float(t[i]), q[i], v[i])
        return out


@dataclass(frozen=True, eq=False)
class FunctionLaw(Law):
    """A plain function ``u = function(t, q, v)`` as a `Law` (no capabilities)."""

    function: Callable[[float, np.ndarray, np.ndarray], np.ndarray]

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.function(t, q, v)


def as_law(law) -> Law | None:
    """``law`` as a `Law`: None stays None (no control), a function is wrapped."""
    if law is None or isinstance(law, Law):
        return law
    if not callable(law):
        raise ValueError(f'`law` must be a Law or a function law(t, q, v); got {law!r:.80}')
    return FunctionLaw(law)
