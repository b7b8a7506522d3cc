"""What ``ucm reproduce`` re-runs of the beam (`ucm_dynamics.reproduction`): Mylapilli
2015 ch. 5 (free fall: locking, solvers, energy, materials) and ch. 6 (tracking control),
with docs/spec/beam.md where the thesis gives no number.
"""

from __future__ import annotations

import numpy as np

from ucm_dynamics import reproduction as rp
from ucm_dynamics.beam.analysis import tip
from ucm_dynamics.reproduction import Example, Reproduction, Row


def _beam(name, title, scenario, full, quick, cost, overrides=(), plots=('shapes.png', 'tip.png')):
    return Example(
        name,
        title,
        scenario,
        full,
        quick,
        overrides=overrides,
        cost=cost,
        plots=plots,
    )


_CIRCLE = ('tip_yz.png', 'constraint_error.png')

EXAMPLES: tuple[Example, ...] = (
    _beam(
        'beam_locking_full',
        '5 elements, full integration, full clamp',
        'beam_5_locking',
        0.2,
        0.13,
        20,
        overrides=(('integrator.dt', 3.3e-6),),
    ),
    _beam(
        'beam_locking_partial',
        '5 elements, full integration, partial clamp',
        'beam_5_locking',
        0.2,
        0.13,
        20,
        overrides=(('integrator.dt', 3.3e-6), ('beam.clamp', 'partial')),
        plots=(),
    ),
    _beam(
        'beam_locking_sri',
        '5 elements, SRI (no locking)',
        'beam_5_locking',
        0.113,
        0.113,
        15,
        overrides=(('integrator.dt', 3.3e-6), ('beam.integration', 'sri')),
        plots=(),
    ),
    _beam('beam_8_verlet', '8 elements, SRI, Verlet 3.3e-6 s', 'beam_8_verlet', 0.5, 0.1, 40),
    _beam(
        'beam_8_rk4',
        '8 elements, SRI, RK4 4e-6 s',
        'beam_8_verlet',
        0.5,
        0.1,
        60,
        overrides=(('integrator.method', 'rk4'), ('integrator.dt', 4e-6)),
        plots=(),
    ),
    _beam(
        'beam_neo_hookean',
        '30 elements, SRI, Neo-Hookean',
        'beam_30_sri',
        0.5,
        0.03,
        120,
        overrides=(('beam.material', 'neo_hookean'),),
    ),
    _beam(
        'beam_mooney_rivlin',
        '30 elements, SRI, Mooney-Rivlin',
        'beam_30_sri',
        0.5,
        0.03,
        120,
        overrides=(('beam.material', 'mooney_rivlin'),),
        plots=(),
    ),
    _beam(
        'beam_yeoh',
        '30 elements, SRI, Yeoh',
        'beam_30_sri',
        0.5,
        0.03,
        120,
        overrides=(('beam.material', 'yeoh'),),
        plots=(),
    ),
    Example(
        'beam_ctrl_ex1',
        'Ch. 6 Ex. 1, tip clamped (12 rows)',
        'beam_ctrl_ex1_clamp_tip',
        0.5,
        0.05,
        probes=(('max_phi',), ('force_y_share',)),
        plots=('shapes.png', 'constraint_error.png'),
        cost=150,
    ),
    Example(
        'beam_ctrl_ex2',
        'Ch. 6 Ex. 2, tip clamped, node 21 pinned (15 rows)',
        'beam_ctrl_ex2_pin_two_nodes',
        0.5,
        0.05,
        probes=(('max_phi',), ('force_y_share',)),
        plots=('shapes.png', 'constraint_error.png'),
        cost=150,
    ),
    Example(
        'beam_ctrl_ex3',
        'Ch. 6 Ex. 3, tip on a circle, stabilised',
        'beam_ctrl_ex3_circle_stabilised',
        0.5,
        0.1,
        probes=(
            ('max_phi',),
            ('phi_at', 0.1),
            ('phi_at', 0.5),
            ('circle_error_minus_exact', 0.05, 200.0, 80.0),
        ),
        plots=_CIRCLE,
        cost=700,
    ),
    Example(
        'beam_ctrl_ex4',
        'Ch. 6 Ex. 4, tip spirals onto the circle',
        'beam_ctrl_ex4_circle_smooth',
        0.5,
        None,
        probes=(('max_phi',), ('phi_at', 0.5), ('tip_on_circle_from', 0.05, 0.01)),
        plots=_CIRCLE,
        cost=700,
    ),
)

ROWS: tuple[Row, ...] = (
    # -- beam: locking (thesis Sec. 5.8.1, Fig. 5.3) --------------------------------------
    Row(
        'beam_locking_full',
        'lowest tip z',
        'm',
        'tip_lowest_z_m',
        -0.04,
        'thesis Sec. 5.8.1, Fig. 5.3',
        'thesis',
        ('abs', 0.002),
        'read off Fig. 5.3 (two digits)',
    ),
    Row(
        'beam_locking_full',
        'lowest tip z at',
        's',
        'tip_lowest_time_s',
        0.115,
        'thesis Fig. 5.3 (c)',
        'thesis',
        ('abs', 0.005),
        'the panel nearest the lowest point',
    ),
    Row(
        'beam_locking_full',
        'lowest tip z',
        'm',
        'tip_lowest_z_m',
        -0.039,
        'spec §15',
        'spec',
        ('abs', 5e-4),
        'printed to three decimals',
    ),
    Row(
        'beam_locking_full',
        'lowest tip z at',
        's',
        'tip_lowest_time_s',
        0.113,
        'spec §15',
        'spec',
        ('abs', 0.002),
        'the record period (1 ms) and the printed digits',
    ),
    Row(
        'beam_locking_partial',
        'lowest tip z',
        'm',
        'tip_lowest_z_m',
        -0.04,
        'thesis Fig. 5.3 (partial clamp, blue: coincides)',
        'thesis',
        ('abs', 0.002),
        'read off Fig. 5.3 (two digits)',
    ),
    Row(
        'beam_locking_sri',
        'tip z at 0.113 s (SRI, the same beam)',
        'm',
        'tip_end_m[2]',
        'below the locked −0.04 (SRI removes locking)',
        'thesis Sec. 5.8.1',
        'thesis',
        ('below', -0.045),
        "falls clearly past the locked beam's lowest point",
    ),
    # -- beam: solvers and energy (thesis Sec. 5.8.3, 5.8.6) ------------------------------
    Row(
        'beam_8_verlet',
        'max |tip(Verlet) − tip(RK4)|',
        'm',
        'tip',
        '~1e-8',
        'thesis Sec. 5.8.3',
        'thesis',
        ('below', 5e-8),
        'an order of magnitude ("~1e-8")',
        other='beam_8_rk4',
        combine='tip_difference',
    ),
    Row(
        'beam_8_verlet',
        'max |E − E0| (T + U_el + V_grav)',
        'J',
        'energy_drift_J',
        '~1e-11',
        'spec §15 (thesis Sec. 5.8.6.2: conserved)',
        'spec',
        ('below', 1e-9),
        'against |V_grav| up to 3.4e-2 J: a relative drift below 3e-8',
    ),
    # -- beam: materials (thesis Sec. 5.8.7, qualitative) ---------------------------------
    *(
        Row(
            name,
            'lowest tip z',
            'm',
            'tip_lowest_z_m',
            -0.333,
            'spec §15 ("about a third of a metre"); thesis Sec. 5.8.7 (qualitative)',
            'spec',
            ('abs', 0.02),
            '"about a third": the materials differ by 4 mm',
            full_only=True,
        )
        for name in ('beam_neo_hookean', 'beam_mooney_rivlin', 'beam_yeoh')
    ),
    *(
        Row(
            name,
            'tip x at the end',
            'm',
            'tip_end_m[0]',
            '< 0 (whips under the clamp)',
            'spec §15 ("tip x goes negative after ~0.28 s")',
            'spec',
            ('below', 0.0),
            "the spec's description",
            full_only=True,
        )
        for name in ('beam_neo_hookean', 'beam_mooney_rivlin', 'beam_yeoh')
    ),
    *(
        Row(
            name,
            'max |E − E0| / max |V_grav|',
            '1',
            'energy_drift_relative',
            '~3e-10',
            'spec §15 (~1e-11 J of ~0.04 J)',
            'spec',
            ('below', 1e-8),
            'Verlet conserves energy to round-off at this step',
        )
        for name in ('beam_neo_hookean', 'beam_mooney_rivlin', 'beam_yeoh')
    ),
    # -- beam: tracking control (thesis ch. 6) ---------------------------------------------
    Row(
        'beam_ctrl_ex1',
        'max |φ| of the position rows',
        'm',
        'max_phi_position_m',
        '~1e-10',
        'thesis Fig. 6.3',
        'thesis',
        ('below', 1e-10),
        "the thesis's order of magnitude",
    ),
    Row(
        'beam_ctrl_ex1',
        'max |φ| of the slope rows',
        '1',
        'max_phi_slope',
        '~1e-10',
        'thesis Fig. 6.3; spec §15 (1e-10 … 1e-9)',
        'thesis',
        ('below', 1e-9),
        'cond(A M⁻¹ Aᵀ) ≈ 1.7e6 makes round-off of this order (spec §15)',
    ),
    Row(
        'beam_ctrl_ex1',
        'max |F_y| / max |F|',
        '1',
        'max_Fy_over_max_F',
        '0 (x and z only)',
        'thesis Sec. 6.4 (Ex. 1); spec §15 (y ~1e-13)',
        'thesis',
        ('below', 1e-9),
        'round-off of an in-plane motion',
    ),
    Row(
        'beam_ctrl_ex2',
        'max |φ| of the position rows',
        'm',
        'max_phi_position_m',
        '~1e-8',
        'thesis Sec. 6.4 (Ex. 2)',
        'thesis',
        ('below', 1e-8),
        "the thesis's order",
    ),
    Row(
        'beam_ctrl_ex2',
        'max |φ| of the slope rows',
        '1',
        'max_phi_slope',
        '~1e-8',
        'thesis Sec. 6.4 (Ex. 2); spec §15',
        'thesis',
        ('below', 1e-8),
        "the thesis's order",
    ),
    Row(
        'beam_ctrl_ex2',
        'max |F_y| / max |F|',
        '1',
        'max_Fy_over_max_F',
        '0 (x and z only)',
        'thesis Sec. 6.4 (Ex. 2)',
        'thesis',
        ('below', 1e-9),
        'round-off of an in-plane motion',
    ),
    Row(
        'beam_ctrl_ex3',
        'max |φ − φ_exact| (stabilised error ODE)',
        'm',
        'max_phi_minus_exact_m',
        '~2e-15',
        'spec §15',
        'spec',
        ('below', 1e-12),
        "the error obeys φ'' + 160 φ' + 6400 φ = 0 to round-off of |φ| ≤ R",
    ),
    Row(
        'beam_ctrl_ex3',
        'max |φ| at 0.1 s',
        'm',
        'phi_at_0.1_s_m',
        3e-4,
        'spec §15',
        'spec',
        ('rel', 0.2),
        'printed to one digit ("~3e-4")',
    ),
    Row(
        'beam_ctrl_ex3',
        'max |φ| at 0.5 s',
        'm',
        'phi_at_0.5_s_m',
        '~1e-14',
        'thesis Sec. 6.4 (Ex. 3)',
        'thesis',
        ('below', 1e-13),
        "the thesis's order",
        full_only=True,
    ),
    Row(
        'beam_ctrl_ex4',
        'tip within 1 % of R for good from',
        's',
        'tip_within_0.01_of_R_from_s',
        0.12,
        'spec §15 (ln(100)/α = 0.115 s)',
        'spec',
        ('abs', 0.01),
        'the record period and the printed digits',
    ),
    Row(
        'beam_ctrl_ex4',
        'max |φ| at 0.5 s',
        'm',
        'phi_at_0.5_s_m',
        '~1e-14',
        'thesis Sec. 6.4 (Ex. 4)',
        'thesis',
        ('below', 1e-13),
        "the thesis's order",
        full_only=True,
        not_reproducible='c = k = 0: nothing pulls the round-off back; RK4 alone on the '
        'target drifts the same way over 2e5 steps (docs/beam.md, "The four examples")',
    ),
)


def _position_rows(names) -> np.ndarray:
    """Rows that constrain a node's position (``nodeK.r.x``), not its slopes."""
    return np.array([name.split('.')[1] == 'r' for name in names])


def max_phi(rec) -> dict:
    """max |φ| over the run of the position rows [m] and of the slope rows [-]."""
    error = rp.constraint_error(rec)
    position = _position_rows(error.names)
    phi = np.abs(error.position)
    out = {'max_phi_position_m': float(phi[:, position].max())}
    if np.any(~position):
        out['max_phi_slope'] = float(phi[:, ~position].max())
    return out


def phi_at(rec, when: float) -> dict:
    """max |φ| over the rows at `when` [m or -]."""
    error = rp.constraint_error(rec)
    k = rp.sample_at(error.t, when)
    value = None if k is None else float(np.max(np.abs(error.position[k])))
    return {f'phi_at_{when:g}_s_m': value}


def circle_error_minus_exact(rec, radius: float, omega: float, rate: float) -> dict:
    """max |φ − φ_exact| [m] of a stabilised circle (Ex. 3, spec §13): with
    φ0 = (0, 0, −R), φ0' = (0, −Rω, 0) and c = 2 rate, k = rate², the error is exactly
    φ(t) = (φ0 + (φ0' + rate φ0) t) e^{−rate t}."""
    error = rp.constraint_error(rec)
    rows = {name.rsplit('.', 1)[-1]: j for j, name in enumerate(error.names)}
    t = error.t
    exact_y = -radius * omega * t * np.exp(-rate * t)
    exact_z = (-radius - rate * radius * t) * np.exp(-rate * t)
    worst = max(
        np.max(np.abs(error.position[:, rows['y']] - exact_y)),
        np.max(np.abs(error.position[:, rows['z']] - exact_z)),
    )
    return {'max_phi_minus_exact_m': float(worst)}


def tip_on_circle_from(rec, radius: float, fraction: float) -> dict:
    """First time [s] after which the tip's distance from the x-axis stays within
    `fraction` of `radius` (Ex. 4: "reaches the circle")."""
    from ucm_dynamics.lattice.analysis import settling_time  # the energy's settling, reused

    xyz = tip(rec)
    off = np.abs(np.hypot(xyz[:, 1], xyz[:, 2]) - radius) > fraction * radius
    return {f'tip_within_{fraction:g}_of_R_from_s': settling_time(rec.t, off)}


def force_y_share(rec) -> dict:
    """max |F_y| / max |F| over the node position forces (Ex. 1-2: control in x and z)."""
    rows = [j for j, name in enumerate(rec.control_names) if '.r.' in name]
    forces = np.abs(rec.control[:, rows])
    y = [k for k, j in enumerate(rows) if rec.control_names[j].endswith('.r.y')]
    return {'max_Fy_over_max_F': float(forces[:, y].max() / forces.max())}


def series(rec) -> dict:
    """The tip over the run (``tip``: [t, x, y, z])."""
    xyz = tip(rec)
    return {'tip': rp.thin(rec.t, xyz[:, 0], xyz[:, 1], xyz[:, 2])}


_BY_NAME = {e.name: e for e in EXAMPLES}


def _locking(outcomes: dict[str, rp.Outcome], quick: bool) -> rp.Overlay | None:
    names = ('beam_locking_full', 'beam_locking_partial', 'beam_locking_sri')
    runs = [n for n in names if 'tip' in rp.series_of(outcomes, n)]
    if not runs:
        return None
    plt = rp.pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for name in runs:
        t, _, _, z = (np.asarray(c) for c in outcomes[name].series['tip'])
        ax.plot(t, z, lw=1.0, label=f'ucm: {_BY_NAME[name].title}')
    ax.plot(
        [0.115], [-0.04], 'kx', ms=9, mew=2, label='thesis Fig. 5.3: lowest −0.04 m at 0.115 s'
    )
    ax.set_xlabel('t [s]')
    ax.set_ylabel('tip z [m]')
    ax.legend(fontsize=8)
    commands = '; '.join(_BY_NAME[n].command_in(quick) for n in runs)
    caption = (
        'Locking (thesis Sec. 5.8.1, Fig. 5.3): the tip height of the 5-element beam '
        f'with full integration (both clamps) and with SRI. Commands: `{commands}`'
    )
    return rp.Overlay('beam_locking.png', fig, caption)


def _materials(outcomes: dict[str, rp.Outcome], quick: bool) -> rp.Overlay | None:
    names = ('beam_neo_hookean', 'beam_mooney_rivlin', 'beam_yeoh')
    runs = [n for n in names if 'tip' in rp.series_of(outcomes, n)]
    if not runs:
        return None
    plt = rp.pyplot()
    fig, (path_ax, z_ax) = plt.subplots(1, 2, figsize=(11, 4))
    for name in runs:
        t, x, _, z = (np.asarray(c) for c in outcomes[name].series['tip'])
        path_ax.plot(x, z, lw=1.0, label=_BY_NAME[name].title)
        z_ax.plot(t, z, lw=1.0, label=_BY_NAME[name].title)
    path_ax.set_xlabel('tip x [m]')
    path_ax.set_ylabel('tip z [m]')
    path_ax.set_aspect('equal', adjustable='datalim')
    path_ax.set_title('tip paths (xz-plane)', fontsize=9)
    z_ax.axhline(-1 / 3, color='k', ls=':', lw=0.8, label='spec §15: about a third of a metre')
    z_ax.set_xlabel('t [s]')
    z_ax.set_ylabel('tip z [m]')
    z_ax.legend(fontsize=8)
    commands = '; '.join(_BY_NAME[n].command_in(quick) for n in runs)
    caption = (f'The three materials (thesis Sec. 5.8.7, qualitative): tip paths and heights '
               f'of the 30-element SRI beam. Commands: `{commands}`')  # fmt: skip
    return rp.Overlay('beam_materials.png', fig, caption)


REPRODUCTION = Reproduction(
    title='Hyperelastic beam: free fall (ch. 5) and tracking control (ch. 6)',
    examples=EXAMPLES,
    rows=ROWS,
    probes={
        'max_phi': max_phi,
        'phi_at': phi_at,
        'circle_error_minus_exact': circle_error_minus_exact,
        'tip_on_circle_from': tip_on_circle_from,
        'force_y_share': force_y_share,
    },
    series=series,
    plot_figures={
        'shapes.png': 'thesis Figs. 5.3, 5.14-5.20 (deformed beam)',
        'tip.png': 'thesis Sec. 5.8 (tip path)',
        'tip_yz.png': 'thesis Figs. 6.9-6.14 (tip on the circle)',
        'constraint_error.png': 'thesis Figs. 6.3-6.6 (constraint errors)',
    },
    overlays=(_locking, _materials),
)
