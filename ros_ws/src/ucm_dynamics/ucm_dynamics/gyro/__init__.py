"""Coupled gyroscopes: master-slave synchronisation (spec lattice_and_gyros.md §3)."""

from ucm_dynamics.gyro.control import (
    ClosedLoop,
    NoControl,
    SyncLaw,
    error_solution,
    tracking_matrix,
)
from ucm_dynamics.gyro.coupling import TYPES as COUPLING_TYPES
from ucm_dynamics.gyro.coupling import Bond, Coupling
from ucm_dynamics.gyro.model import (
    FORMS,
    NON_SLEEPING,
    PARAMETER_NAMES,
    SLEEPING,
    GyroGroup,
    Gyros,
    GyroSingularity,
    GyroSystem,
    SingularityGuard,
)

__all__ = [
    'COUPLING_TYPES',
    'FORMS',
    'NON_SLEEPING',
    'PARAMETER_NAMES',
    'SLEEPING',
    'Bond',
    'ClosedLoop',
    'Coupling',
    'GyroGroup',
    'GyroSingularity',
    'GyroSystem',
    'Gyros',
    'NoControl',
    'SingularityGuard',
    'SyncLaw',
    'error_solution',
    'tracking_matrix',
]
