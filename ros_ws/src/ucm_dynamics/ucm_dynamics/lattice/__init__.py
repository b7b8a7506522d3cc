"""Nonlinear lattice plant: model, spring families, energy control (lattice spec §2)."""

from ucm_dynamics.lattice.control import (
    EnergyLaw,
    energy_constraint_matrices,
    energy_control_force,
    energy_control_force_uk,
    placement_is_sufficient,
)
from ucm_dynamics.lattice.model import Lattice, draw_mixed_lattice, draw_toda_lattice

__all__ = [
    'EnergyLaw',
    'Lattice',
    'draw_mixed_lattice',
    'draw_toda_lattice',
    'energy_constraint_matrices',
    'energy_control_force',
    'energy_control_force_uk',
    'placement_is_sufficient',
]
