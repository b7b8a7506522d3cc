"""The hyperelastic ANCF cantilever in reduced coordinates (spec §1–§10).

Equations of motion (5.36) with e = B f + C (§8):

    M_f f̈ = Q_ext,f − Q_el,f(f) + u,     M_f = BᵀMB,  Q_·,f = Bᵀ Q_·

where u is a generalised control force in f-space (zero for the free fall of ch. 5).
`BeamPhysics` is the beam's physics as a `ucm_dynamics.system.System`, pure and frozen:
`accel(t, f, fdot, u)` and `energies(f, fdot)` never mutate it, so one model serves the
plant node, the controller and the tests. The modules built on it (tangent, stability,
constraints, control, implicit, diagnostics) take a `BeamPhysics`; `ucm_dynamics.beam.model
.BeamModel` adds the capabilities that call into them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import functools
import math

import numpy as np

from ucm_dynamics.beam import boundary, elastic_compiled, elements, mass, materials, quadrature
from ucm_dynamics.system import MassOperator, System

BACKENDS = ('numba',)
MAX_ELEMENTS = 1000


def _positive(name: str, value, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f'`{name}` must be a finite number [{unit}], got {value!r}')
    if value <= 0.0:
        raise ValueError(f'`{name}` must be > 0 [{unit}], got {value!r}')
    return float(value)


@dataclass(frozen=True)
class BeamParams:
    """Validated beam parameters; thesis ch. 5 defaults (spec §1).

    Attributes
    ----------
    element : str
        ``'classical'`` (default), ``'lower'`` or ``'3253'`` (§2).
    n_elements : int
        Number of equal elements, 1 … 1000.
    clamp : str
        ``'full'`` (default) or ``'partial'`` (§8).
    integration : str
        ``'sri'`` (default), ``'full'`` or ``'reduced'`` (§7).
    material : Material
        Default Neo-Hookean, μ = 1.906036 MPa, κ = 1e9 Pa.
    length, width, height : float, [m]
        L = 0.35, b = 7e-3 (y), h = 5e-3 (z).
    density : float, [kg/m³]
        ρ = 2150.
    gravity : float, [m/s²]
        g = 9.81, acting along −z [R-1]; 0 is allowed.
    backend : str
        Elastic-force kernel: ``'numba'``, the compiled kernels of ``elastic_compiled`` (the
        one implementation; its numpy oracle lives in the tests).
    """

    element: str = 'classical'
    n_elements: int = 8
    clamp: str = 'full'
    integration: str = 'sri'
    material: materials.Material = field(default_factory=materials.neo_hookean)
    length: float = 0.35
    width: float = 7e-3
    height: float = 5e-3
    density: float = 2150.0
    gravity: float = 9.81
    backend: str = 'numba'

    def __post_init__(self) -> None:
        elements.validate_element(self.element)
        boundary.validate_clamp(self.clamp)
        quadrature.validate_scheme(self.integration)
        n = self.n_elements
        if (
            isinstance(n, bool)
            or not isinstance(n, int | np.integer)
            or not 1 <= n <= MAX_ELEMENTS
        ):
            raise ValueError(f'`n_elements` must be an integer in 1..{MAX_ELEMENTS}, got {n!r}')
        if not isinstance(self.material, materials.Material):
            raise ValueError(f'`material` must be a Material, got {self.material!r}')
        for name in ('length', 'width', 'height'):
            _positive(name, getattr(self, name), 'm')
        _positive('density', self.density, 'kg/m^3')
        g = self.gravity
        if isinstance(g, bool) or not isinstance(g, int | float) or not math.isfinite(g) or g < 0:
            raise ValueError(f'`gravity` must be a finite number >= 0 [m/s^2], got {g!r}')
        if self.backend not in BACKENDS:
            raise ValueError(f'`backend` must be one of {BACKENDS}, got {self.backend!r}')

    @property
    def element_length(self) -> float:
        """l = L / n_e [m]."""
        return self.length / self.n_elements


@dataclass(frozen=True, eq=False)
class BeamPhysics(System):
    """Precomputed, immutable beam: quadrature gradients, clamp, factorised mass, gravity.

    Build with ``BeamModel.from_params`` (the beam's `System` with its capabilities). State
    vectors are reduced coordinates f and ḟ of length `n_free`, in node-major order with
    node 1's fixed entries removed.
    """

    params: BeamParams
    reference: np.ndarray
    clamp: boundary.Clamp
    scalar_mass: np.ndarray
    mass_solver: boundary.MassSolver
    gravity_force: np.ndarray
    gravity_force_f: np.ndarray
    grads_dist: np.ndarray
    w_dist: np.ndarray
    grads_vol: np.ndarray
    w_vol: np.ndarray
    material_code: int
    material_params: np.ndarray
    kernel: Callable = field(repr=False)

    @classmethod
    def from_params(cls, params: BeamParams | None = None, **overrides) -> BeamPhysics:
        """Build a model from `BeamParams` and/or flat overrides.

        Flat names: the `BeamParams` fields plus ``material`` given as a model name
        (``'neo_hookean'``, ``'mooney_rivlin'``, ``'yeoh'``) and its constants ``mu`` (Neo-
        Hookean), ``mu10``, ``mu01``, ``mu20``, ``mu30``, ``kappa`` [Pa]. Example:
        ``BeamModel.from_params(n_elements=30, material='yeoh', kappa=1e9)``.
        """
        base = params if params is not None else BeamParams()
        constants = {
            k: overrides.pop(k)
            for k in ('mu', 'mu10', 'mu01', 'mu20', 'mu30', 'kappa')
            if k in overrides
        }
        material = overrides.pop('material', None)
        if isinstance(material, str):
            overrides['material'] = materials.from_name(material, **constants)
        elif material is not None:
            overrides['material'] = material
        elif constants:
            overrides['material'] = materials.from_name(base.material.model, **constants)
        unknown = set(overrides) - set(BeamParams.__dataclass_fields__)
        if unknown:
            raise ValueError(f'unknown beam parameter(s) {sorted(unknown)}')
        fields = {name: getattr(base, name) for name in BeamParams.__dataclass_fields__}
        fields.update(overrides)
        return cls.build(BeamParams(**fields))

    @classmethod
    def build(cls, p: BeamParams) -> BeamPhysics:
        """Precompute everything the equations of motion need for parameters ``p``."""
        l = p.element_length
        reference = elements.reference_nodes(p.element, p.n_elements, p.length)
        clamp = boundary.Clamp.build(p.element, p.clamp, reference)
        m = mass.mass_scalar(p.element, p.n_elements, p.length, p.width, p.height, p.density)
        Q_ext = mass.gravity_force(
            p.element, p.n_elements, p.length, p.width, p.height, p.density, p.gravity
        )
        (x_dist, w_dist), (x_vol, w_vol) = quadrature.scheme_rules(
            p.integration, l, p.width, p.height
        )
        return cls(
            params=p,
            reference=reference,
            clamp=clamp,
            scalar_mass=m,
            mass_solver=boundary.MassSolver(m, clamp.free),
            gravity_force=Q_ext,
            gravity_force_f=clamp.reduce(Q_ext),
            grads_dist=np.ascontiguousarray(elements.shape_gradients(p.element, x_dist, l)),
            w_dist=w_dist,
            grads_vol=np.ascontiguousarray(elements.shape_gradients(p.element, x_vol, l)),
            w_vol=w_vol,
            material_code=p.material.code,
            material_params=p.material.params,
            kernel=elastic_compiled.elastic_force_numba,
        )

    # --- sizes and coordinates -------------------------------------------------------------

    @property
    def n_free(self) -> int:
        """Number of reduced coordinates n_f."""
        return int(self.clamp.free.size)

    @property
    def n(self) -> int:
        """Number of generalised coordinates (`n_free`)."""
        return int(self.clamp.free.size)

    @functools.cached_property
    def names(self) -> tuple[str, ...]:
        """``node<k>.<vector>.<x|y|z>`` for every free coordinate (nodes 1-based; vector r,
        rx, ry, rz, ryz)."""
        ops = elements.nodal_operators(self.params.element)
        labels = ['r' if op == '1' else f'r{op}' for op in ops]
        out = []
        for e_index in self.clamp.free:
            node, rest = divmod(int(e_index), 3 * len(ops))
            vector, component = divmod(rest, 3)
            out.append(f'node{node + 1}.{labels[vector]}.{"xyz"[component]}')
        return tuple(out)

    @property
    def n_nodes(self) -> int:
        return self.params.n_elements + 1

    @property
    def vectors_per_node(self) -> int:
        return self.reference.shape[1]

    def nodes(self, f: np.ndarray) -> np.ndarray:
        """Nodal vectors E, shape (n_nodes, P, 3), of reduced coordinates f (e = B f + C)."""
        return self.clamp.expand(f).reshape(self.reference.shape)

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(f0, ḟ0): the straight beam at rest, stress-free (spec §9)."""
        return self.clamp.reduce(self.reference).copy(), np.zeros(self.n_free)

    # --- forces and energies ---------------------------------------------------------------

    @property
    def kernel_args(self) -> tuple:
        """The arguments after E of the elastic kernels (docs/architecture.md, "Beam kernels")."""
        return (
            self.grads_dist,
            self.w_dist,
            self.grads_vol,
            self.w_vol,
            self.material_code,
            self.material_params,
        )

    def elastic_force(self, f: np.ndarray) -> np.ndarray:
        """Q_el,f = Bᵀ ∂U/∂e at e = B f + C, shape (n_f,)."""
        return self.kernel(self.nodes(f), *self.kernel_args).reshape(-1)[self.clamp.free]

    def elastic_energy(self, f: np.ndarray) -> float:
        """U_el [J] with the force's quadrature (spec §10): ``elastic_compiled``'s energy,
        whose exact gradient the elastic force is."""
        return elastic_compiled.elastic_energy_numba(self.nodes(f), *self.kernel_args)

    def kinetic_energy(self, fdot: np.ndarray) -> float:
        """T = ½ ḟᵀ M_f ḟ [J]."""
        if self.mass_solver.kronecker:
            V = np.asarray(fdot).reshape(-1, 3)
            return 0.5 * float(np.sum(V * (self.mass_solver.matrix @ V)))
        return 0.5 * float(fdot @ (self.mass_solver.matrix @ fdot))

    def gravitational_energy(self, f: np.ndarray) -> float:
        """V_grav = −Q_extᵀ e = ρ g ∫ r_z dV [J] (spec §10)."""
        return -float(self.gravity_force.reshape(-1) @ self.clamp.expand(f))

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Total T + U_el + V_grav [J]; 0 at the rest start, conserved without control."""
        return self.kinetic_energy(v) + self.elastic_energy(q) + self.gravitational_energy(q)

    def energies(self, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
        """Kinetic T, elastic U_el, gravitational V_grav and total energy [J] (spec §10)."""
        T = self.kinetic_energy(v)
        U = self.elastic_energy(q)
        V = self.gravitational_energy(q)
        return {'kinetic': T, 'elastic': U, 'gravitational': V, 'total': T + U + V}

    @functools.cached_property
    def _mass(self) -> MassOperator:
        solver = self.mass_solver
        dense = solver.dense()
        rows, cols = np.nonzero(dense)
        kd = int(np.max(cols - rows, initial=0))
        band = np.zeros((kd + 1, dense.shape[0]))
        for k in range(kd + 1):  # band[kd - k, j] = M[j - k, j]
            band[kd - k, k:] = np.diagonal(dense, k)
        band.setflags(write=False)
        return MassOperator.banded(band, apply=self.mass_times, solve=solver.solve,
                                   matrix=solver.dense)  # fmt: skip

    def mass(self, q: np.ndarray) -> MassOperator:
        """The constant reduced mass M_f = BᵀMB (banded; solved with its Cholesky factor)."""
        return self._mass

    def mass_times(self, x: np.ndarray) -> np.ndarray:
        """M_f x for x of shape (n_f,) or (n_f, k)."""
        solver = self.mass_solver
        if solver.kronecker:  # m_f acts on the node index, the same on x, y, z and columns
            return (solver.matrix @ x.reshape(solver.matrix.shape[0], -1)).reshape(x.shape)
        return solver.matrix @ x

    def applied_force(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Q_ext,f − Q_el,f(f) [N, N·m] (no velocity-dependent force)."""
        return self.gravity_force_f - self.elastic_force(q)

    def accel(
        self, t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray | None = None
    ) -> np.ndarray:
        """f̈ = M_f⁻¹ (Q_ext,f − Q_el,f(f) + u) (spec §8).

        Parameters
        ----------
        t : float, [s]
            Unused (the plant is autonomous); kept for the shared ``accel(t, q, v)`` form.
        q, v : ndarray, shape (n_f,)
            f and ḟ.
        u : ndarray, shape (n_f,), optional
            Generalised control force in f-space.
        """
        rhs = self.gravity_force_f - self.elastic_force(q)
        if u is not None:
            rhs = rhs + u
        return self.mass_solver.solve(rhs)

    def free_index(self, node: int, vector: str, component: int) -> int:
        """0-based index in f of e's ``component`` of nodal ``vector`` at 0-based ``node``.

        Example: the tip position x is ``free_index(n_e, '1', 0)`` = 12(n_e − 1) for the
        fully clamped classical beam (spec §8).
        """
        ops = elements.nodal_operators(self.params.element)
        e_index = (node * len(ops) + ops.index(vector)) * 3 + component
        position = np.searchsorted(self.clamp.free, e_index)
        if position >= self.n_free or self.clamp.free[position] != e_index:
            raise ValueError(f'coordinate ({node}, {vector!r}, {component}) is clamped')
        return int(position)
