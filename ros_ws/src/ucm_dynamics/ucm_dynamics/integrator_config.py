"""How to integrate: the ``integrator.*`` settings of a scenario (`IntegratorConfig`).

Methods: the fixed-step ``verlet``, ``modified_verlet`` and ``rk4`` (a step ``dt`` [s]),
scipy's adaptive methods (tolerances ``rtol``, ``atol``), and the implicit
``generalized_alpha`` (``dt``, ``rho_inf``, ``newton_tol``, ``max_iterations``). The
integrators themselves are :mod:`ucm_dynamics.integrators` and :mod:`.generalized_alpha`.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

__all__ = [
    'ADAPTIVE_METHODS',
    'DEFAULT_NEWTON_TOL',
    'DEFAULT_RHO_INF',
    'FIXED_STEP_METHODS',
    'IMPLICIT_METHODS',
    'MAX_ITERATIONS',
    'METHODS',
    'IntegratorConfig',
    'validate_max_iterations',
    'validate_method',
    'validate_newton_tol',
    'validate_rho_inf',
]

#: generalized-α defaults: spectral radius at infinite frequency, accepted size of the last
#: Newton correction (units of q), Newton corrections per fresh factor within a step
DEFAULT_RHO_INF = 0.9
DEFAULT_NEWTON_TOL = 1e-8
MAX_ITERATIONS = 10

FIXED_STEP_METHODS = ('verlet', 'modified_verlet', 'rk4')
ADAPTIVE_METHODS = ('DOP853', 'RK45', 'RK23', 'Radau', 'BDF', 'LSODA')
IMPLICIT_METHODS = ('generalized_alpha',)
METHODS = FIXED_STEP_METHODS + ADAPTIVE_METHODS + IMPLICIT_METHODS


@dataclass(frozen=True)
class IntegratorConfig:
    """How to integrate: method name, fixed step ``dt`` [s] or tolerances.

    ``rho_inf`` (spectral radius at infinite frequency, in [0, 1]), ``newton_tol``
    (accepted size of the last Newton correction, units of q) and ``max_iterations``
    (Newton corrections per fresh factor within a step) are used by
    ``'generalized_alpha'`` only.
    """

    method: str = 'DOP853'
    dt: float | None = None
    rtol: float = 1e-10
    atol: float = 1e-13
    rho_inf: float = DEFAULT_RHO_INF
    newton_tol: float = DEFAULT_NEWTON_TOL
    max_iterations: int = MAX_ITERATIONS

    def __post_init__(self) -> None:
        validate_method(
            self.method,
            self.dt,
            self.rtol,
            self.atol,
            rho_inf=self.rho_inf,
            newton_tol=self.newton_tol,
            max_iterations=self.max_iterations,
        )


def validate_method(
    method: str,
    dt: float | None,
    rtol: float,
    atol: float,
    *,
    rho_inf: float = DEFAULT_RHO_INF,
    newton_tol: float = DEFAULT_NEWTON_TOL,
    max_iterations: int = MAX_ITERATIONS,
) -> None:
    """Raise ValueError naming the argument when the integrator settings are unusable."""
    if method not in METHODS:
        raise ValueError(f'`method` must be one of {", ".join(METHODS)}; got {method!r}')
    if method in IMPLICIT_METHODS:
        validate_rho_inf(rho_inf)
        validate_newton_tol(newton_tol)
        validate_max_iterations(max_iterations)
    if method in FIXED_STEP_METHODS or method in IMPLICIT_METHODS:
        if dt is None or not (math.isfinite(dt) and dt > 0):
            raise ValueError(f'`dt` must be a positive step [s] for method {method!r}; got {dt}')
    else:
        if not (math.isfinite(rtol) and 0 < rtol < 1):
            raise ValueError(f'`rtol` must lie in (0, 1); got {rtol}')
        if not (math.isfinite(atol) and atol > 0):
            raise ValueError(f'`atol` must be positive; got {atol}')


def validate_rho_inf(rho_inf: float) -> None:
    if isinstance(rho_inf, bool) or not isinstance(rho_inf, int | float):
        raise ValueError(f'`rho_inf` must be a number in [0, 1]; got {rho_inf!r}')
    if not (math.isfinite(rho_inf) and 0.0 <= rho_inf <= 1.0):
        raise ValueError(f'`rho_inf` must lie in [0, 1]; got {rho_inf}')


def validate_newton_tol(newton_tol: float) -> None:
    if isinstance(newton_tol, bool) or not isinstance(newton_tol, int | float):
        raise ValueError(f'`newton_tol` must be a positive number; got {newton_tol!r}')
    if not (math.isfinite(newton_tol) and newton_tol > 0):
        raise ValueError(f'`newton_tol` must be positive (units of q); got {newton_tol}')


def validate_max_iterations(max_iterations: int) -> None:
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int | np.integer):
        raise ValueError(f'`max_iterations` must be an integer >= 1; got {max_iterations!r}')
    if max_iterations < 1:
        raise ValueError(f'`max_iterations` must be an integer >= 1; got {max_iterations}')
