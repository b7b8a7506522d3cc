"""Incompressible hyperelastic materials with a distortional/volumetric split (spec §5–§6).

Energy per unit reference volume, U = U_dist(Ī1, Ī2) + ½ κ (J − 1)², with the distortional
invariants Ī1 = J^{−2/3} I1 and Ī2 = J^{−4/3} I2 [R-5]:

- Neo-Hookean (5.26):  U_dist = μ10 (Ī1 − 3), μ10 = μ/2 [R-6];
- Mooney–Rivlin (5.28): U_dist = μ10 (Ī1 − 3) + μ01 (Ī2 − 3);
- Yeoh (5.30):          U_dist = μ10 (Ī1 − 3) + μ20 (Ī1 − 3)² + μ30 (Ī1 − 3)³.

All functions take deformation gradients F of shape (..., 3, 3) and work elementwise over
the leading axes. Kernels receive a material as ``material_code`` (0 Neo-Hookean,
1 Mooney–Rivlin, 2 Yeoh) and ``material_params = [mu10, mu01, mu20, mu30, kappa]`` [Pa]
(docs/architecture.md "Beam kernels"); `Material` builds and validates that pair.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

NEO_HOOKEAN, MOONEY_RIVLIN, YEOH = 0, 1, 2
MATERIAL_CODES = {'neo_hookean': NEO_HOOKEAN, 'mooney_rivlin': MOONEY_RIVLIN, 'yeoh': YEOH}


@dataclass(frozen=True)
class Material:
    """A validated material law; build it with the named constructors below.

    Attributes
    ----------
    model : str
        ``'neo_hookean'``, ``'mooney_rivlin'`` or ``'yeoh'``.
    mu10, mu01, mu20, mu30 : float, [Pa]
        Distortional constants (unused ones are 0).
    kappa : float, [Pa]
        Volumetric penalty coefficient κ.
    """

    model: str
    mu10: float
    mu01: float = 0.0
    mu20: float = 0.0
    mu30: float = 0.0
    kappa: float = 1e9

    def __post_init__(self) -> None:
        if self.model not in MATERIAL_CODES:
            raise ValueError(
                f'`material` must be one of {tuple(MATERIAL_CODES)}, got {self.model!r}'
            )
        for name in ('mu10', 'mu01', 'mu20', 'mu30', 'kappa'):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f'`{name}` must be a finite number [Pa], got {value!r}')
        if self.kappa <= 0.0:
            raise ValueError(f'`kappa` must be > 0 [Pa], got {self.kappa!r}')
        if self.model == 'mooney_rivlin':
            if self.mu10 < 0.0 or self.mu01 < 0.0 or self.mu10 + self.mu01 <= 0.0:
                raise ValueError(
                    '`mu10` and `mu01` must be >= 0 with a positive sum [Pa], got '
                    f'{self.mu10!r}, {self.mu01!r}'
                )
        elif self.mu10 <= 0.0:
            raise ValueError(f'`mu10` must be > 0 [Pa], got {self.mu10!r}')
        unused = {
            'neo_hookean': ('mu01', 'mu20', 'mu30'),
            'mooney_rivlin': ('mu20', 'mu30'),
            'yeoh': ('mu01',),
        }[self.model]
        for name in unused:
            if getattr(self, name) != 0.0:
                raise ValueError(f'`{name}` must be 0 for the {self.model} model')

    @property
    def code(self) -> int:
        """Kernel material code: 0 Neo-Hookean, 1 Mooney–Rivlin, 2 Yeoh."""
        return MATERIAL_CODES[self.model]

    @property
    def params(self) -> np.ndarray:
        """Kernel parameters ``[mu10, mu01, mu20, mu30, kappa]`` [Pa]."""
        return np.array([self.mu10, self.mu01, self.mu20, self.mu30, self.kappa])

    @property
    def shear_modulus(self) -> float:
        """Initial shear modulus 2(μ10 + μ01) [Pa]."""
        return 2.0 * (self.mu10 + self.mu01)


def neo_hookean(mu: float = 1.906036e6, kappa: float = 1e9) -> Material:
    """Neo-Hookean with shear modulus ``mu`` [Pa] (μ10 = μ/2, [R-6]); thesis defaults §1."""
    if not isinstance(mu, int | float) or not math.isfinite(mu) or mu <= 0.0:
        raise ValueError(f'`mu` must be a finite number > 0 [Pa], got {mu!r}')
    return Material('neo_hookean', mu10=mu / 2.0, kappa=kappa)


def mooney_rivlin(mu10: float = 0.8e6, mu01: float = 0.2e6, kappa: float = 1e9) -> Material:
    """Mooney–Rivlin (5.28); thesis §5.8.7 defaults."""
    return Material('mooney_rivlin', mu10=mu10, mu01=mu01, kappa=kappa)


def yeoh(
    mu10: float = 0.545235e6,
    mu20: float = 0.0610498e6,
    mu30: float = -0.000802537e6,
    kappa: float = 1e9,
) -> Material:
    """Yeoh (5.30); thesis §5.8.7 defaults with μ30 < 0 [R-7]."""
    return Material('yeoh', mu10=mu10, mu20=mu20, mu30=mu30, kappa=kappa)


def from_name(name: str, **constants: float) -> Material:
    """Build a material by model name with optional constants, e.g. ``from_name('yeoh')``."""
    builders = {'neo_hookean': neo_hookean, 'mooney_rivlin': mooney_rivlin, 'yeoh': yeoh}
    if name not in builders:
        raise ValueError(f'`material` must be one of {tuple(builders)}, got {name!r}')
    return builders[name](**constants)


# --- kinematics (spec §5) ------------------------------------------------------------------
#
# The cores below work "component first": Fc[i, j] is an array over all points (shape
# (3, 3, ...)), so each formula is a handful of whole-array numpy operations; this is what
# makes the reference kernel fast. The public functions take (..., 3, 3) and move the axes.

# Rows/columns (i+1, i+2, i+3=i, i+2, i+3, i+4) mod 3: one gather gives the four shifted
# copies of F that the cofactor needs (one fancy index instead of four: ~2x faster here).
_SHIFTS = np.array([1, 2, 0, 2, 0, 1])


def _cf(F: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> component-first view (3, 3, ...)."""
    return np.moveaxis(np.asarray(F, dtype=float), (-2, -1), (0, 1))


def _from_cf(Fc: np.ndarray) -> np.ndarray:
    """Component-first (3, 3, ...) -> (..., 3, 3)."""
    return np.moveaxis(Fc, (0, 1), (-2, -1))


def cofactor_cf(Fc: np.ndarray) -> np.ndarray:
    """cof F, cof_ij = F_{i+1,j+1} F_{i+2,j+2} − F_{i+2,j+1} F_{i+1,j+2} (indices mod 3)."""
    shifted = Fc[np.ix_(_SHIFTS, _SHIFTS)]
    return shifted[:3, :3] * shifted[3:, 3:] - shifted[3:, :3] * shifted[:3, 3:]


def _right_cauchy_green_cf(Fc: np.ndarray) -> np.ndarray:
    """C_ij = Σ_k F_ki F_kj, component first."""
    return np.einsum('ki...,kj...->ij...', Fc, Fc)


def distortional_stress_cf(Fc: np.ndarray, code: int, params: np.ndarray) -> np.ndarray:
    """P_dist of component-first F (see `distortional_stress`)."""
    mu10, mu01, mu20, mu30 = params[0], params[1], params[2], params[3]
    cof = cofactor_cf(Fc)
    J = np.sum(Fc[:, 0] * cof[:, 0], axis=0)
    I1 = np.sum(Fc * Fc, axis=(0, 1))
    j23 = np.cbrt(J) ** -2
    if code == NEO_HOOKEAN:
        W1 = mu10
    elif code == YEOH:
        d1 = j23 * I1 - 3.0
        W1 = mu10 + 2.0 * mu20 * d1 + 3.0 * mu30 * d1**2
    elif code == MOONEY_RIVLIN:
        W1 = mu10
    else:
        raise ValueError(f'`material_code` must be 0, 1 or 2, got {code!r}')
    # W1 dĪ1/dF = 2 W1 J^{-2/3} (F − (I1/3) cof/J), as c F − c I1/(3J) cof
    c = 2.0 * W1 * j23
    P = c * Fc - (c * I1 / (3.0 * J)) * cof
    if code == MOONEY_RIVLIN:
        C = _right_cauchy_green_cf(Fc)
        I2 = 0.5 * (I1**2 - np.sum(C * C, axis=(0, 1)))
        FC = np.einsum('ik...,kj...->ij...', Fc, C)
        P = P + (2.0 * mu01 * j23**2) * (I1 * Fc - FC - (2.0 * I2 / (3.0 * J)) * cof)
    return P


def volumetric_stress_cf(Fc: np.ndarray, kappa: float) -> np.ndarray:
    """P_vol of component-first F (see `volumetric_stress`)."""
    cof = cofactor_cf(Fc)
    J = np.sum(Fc[:, 0] * cof[:, 0], axis=0)
    return (kappa * (J - 1.0)) * cof


def jacobian_cf(Fc: np.ndarray) -> np.ndarray:
    """J = det F of component-first F."""
    return np.sum(Fc[:, 0] * cofactor_cf(Fc)[:, 0], axis=0)


def distortional_energy_cf(Fc: np.ndarray, code: int, params: np.ndarray) -> np.ndarray:
    """U_dist of component-first F (see `distortional_energy`)."""
    mu10, mu01, mu20, mu30 = params[0], params[1], params[2], params[3]
    J = jacobian_cf(Fc)
    I1 = np.sum(Fc * Fc, axis=(0, 1))
    j23 = np.cbrt(J) ** -2
    d1 = j23 * I1 - 3.0
    if code == NEO_HOOKEAN:
        return mu10 * d1
    if code == YEOH:
        return mu10 * d1 + mu20 * d1**2 + mu30 * d1**3
    if code == MOONEY_RIVLIN:
        C = _right_cauchy_green_cf(Fc)
        I2 = 0.5 * (I1**2 - np.sum(C * C, axis=(0, 1)))
        return mu10 * d1 + mu01 * (j23**2 * I2 - 3.0)
    raise ValueError(f'`material_code` must be 0, 1 or 2, got {code!r}')


def volumetric_energy_cf(Fc: np.ndarray, kappa: float) -> np.ndarray:
    """U_vol of component-first F."""
    return 0.5 * kappa * (jacobian_cf(Fc) - 1.0) ** 2


# --- public (..., 3, 3) interface ----------------------------------------------------------


def cofactor(F: np.ndarray) -> np.ndarray:
    """cof F = J F⁻ᵀ = ∂J/∂F, columns [r_y × r_z, r_z × r_x, r_x × r_y] (spec §5)."""
    return _from_cf(cofactor_cf(_cf(F)))


def jacobian(F: np.ndarray) -> np.ndarray:
    """J = det F = r_x · (r_y × r_z)."""
    return jacobian_cf(_cf(F))


def invariants(F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """I1 = tr C, I2 = ½[(tr C)² − tr C²] and C = FᵀF, shape (..., 3, 3)."""
    F = np.asarray(F, dtype=float)
    C = np.swapaxes(F, -1, -2) @ F
    I1 = np.trace(C, axis1=-2, axis2=-1)
    I2 = 0.5 * (I1**2 - np.einsum('...ij,...ji->...', C, C))
    return I1, I2, C


def distortional_invariants(F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Ī1, Ī2, J) with Ī1 = J^{−2/3} I1, Ī2 = J^{−4/3} I2 [R-5]."""
    J = jacobian(F)
    I1, I2, _ = invariants(F)
    j23 = np.cbrt(J) ** -2
    return j23 * I1, j23**2 * I2, J


def distortional_energy(F: np.ndarray, code: int, params: np.ndarray) -> np.ndarray:
    """U_dist(Ī1, Ī2) [J/m³] at each F (spec §6 table)."""
    return distortional_energy_cf(_cf(F), code, params)


def volumetric_energy(F: np.ndarray, kappa: float) -> np.ndarray:
    """U_vol = ½ κ (J − 1)² [J/m³] (5.22)."""
    return volumetric_energy_cf(_cf(F), kappa)


def distortional_stress(F: np.ndarray, code: int, params: np.ndarray) -> np.ndarray:
    """P_dist = W1 ∂Ī1/∂F + W2 ∂Ī2/∂F [Pa] (spec §6).

    ∂Ī1/∂F = 2 J^{−2/3} (F − (I1/3) F⁻ᵀ), ∂Ī2/∂F = 2 J^{−4/3} (I1 F − F C − (2/3) I2 F⁻ᵀ),
    W1 = ∂U/∂Ī1 (NH, MR: μ10; Yeoh: μ10 + 2μ20(Ī1−3) + 3μ30(Ī1−3)²), W2 = ∂U/∂Ī2 = μ01.
    """
    return _from_cf(distortional_stress_cf(_cf(F), code, params))


def volumetric_stress(F: np.ndarray, kappa: float) -> np.ndarray:
    """P_vol = κ (J − 1) cof F [Pa] (spec §6)."""
    return _from_cf(volumetric_stress_cf(_cf(F), kappa))


def energy_density(F: np.ndarray, code: int, params: np.ndarray) -> np.ndarray:
    """Total U = U_dist + U_vol [J/m³] (both at the same point)."""
    return distortional_energy(F, code, params) + volumetric_energy(F, params[4])


def first_piola(F: np.ndarray, code: int, params: np.ndarray) -> np.ndarray:
    """Total P = ∂U/∂F [Pa] (both parts at the same point)."""
    return distortional_stress(F, code, params) + volumetric_stress(F, params[4])


def second_piola_neo_hookean(F: np.ndarray, mu10: float, kappa: float) -> np.ndarray:
    """Neo-Hookean PK2 stress S = 2μ10 J^{−2/3}(I − ⅓ tr C C⁻¹) + κ(J − 1) J C⁻¹ [R-8] [Pa]."""
    J = jacobian(F)
    I1, _, C = invariants(F)
    C_inv = np.linalg.inv(C)
    eye = np.broadcast_to(np.eye(3), C.shape)
    j23 = np.cbrt(J) ** -2
    return (2.0 * mu10 * j23)[..., None, None] * (eye - (I1 / 3.0)[..., None, None] * C_inv) + (
        kappa * (J - 1.0) * J
    )[..., None, None] * C_inv


def second_piola(F: np.ndarray, code: int, params: np.ndarray) -> np.ndarray:
    """PK2 S = F⁻¹ P for any of the three materials [Pa]; equals (5.47) for Neo-Hookean."""
    return np.linalg.solve(F, first_piola(F, code, params))
