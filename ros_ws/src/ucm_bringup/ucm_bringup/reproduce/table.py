"""The examples ``ucm reproduce`` runs and the rows of its report: data, one place.

An `Example` is one run (a built-in scenario with ``--set`` overrides, a duration for
``--quick`` and for ``--full``) or one Lyapunov computation. A `Row` is one number: which
example and which of its numbers (a ``ucm analyze --json`` key, a probe's key, an index into a
list), the reference value and where it is (the thesis's table, figure or section, or the
spec's target where the thesis is wrong, random or unreadable: ``source`` says which), the
check and why it is that, and, where the thesis's number cannot be had, the reason.

Thesis places are Mylapilli 2015 (sections, tables, figures); spec places are
docs/spec/lattice_and_gyros.md and docs/spec/beam.md (§ numbers).
"""

from __future__ import annotations

from dataclasses import dataclass
import shlex

GROUPS = ('lattice', 'gyros', 'beam')

#: the lattice runs' record period [s] (docs/reproduction.md: times carry ± this)
LATTICE_RECORD = 0.05


@dataclass(frozen=True)
class Example:
    """One run of a scenario (``kind='run'``) or one ``ucm lyapunov`` (``'lyapunov'``)."""

    name: str
    group: str
    title: str
    scenario: str
    full: float  # duration of --full [s] (the thesis's)
    quick: float | None  # duration of --quick [s]; None: --full only
    overrides: tuple = ()  # (key, value) pairs, as --set
    kind: str = 'run'
    probes: tuple = ()  # (probe, *arguments), `probes.PROBES`
    plots: tuple = ()  # the plant's plot files shown (`analysis.make_plots` names)
    cost: float = 1.0  # rough wall time of --full [s], to start the long ones first

    def duration(self, quick: bool) -> float:
        return self.quick if quick and self.quick is not None else self.full

    def runs_in(self, quick: bool) -> bool:
        return not quick or self.quick is not None

    def cost_of(self, quick: bool) -> float:
        return self.cost * self.duration(quick) / self.full

    def command(self, duration: float) -> str:
        """The command that gives this example's numbers."""
        sets = [part for key, value in self.overrides for part in ('--set', f'{key}={value}')]
        if self.kind == 'lyapunov':
            return shlex.join(
                [
                    'scripts/ucm',
                    'lyapunov',
                    self.scenario,
                    '--duration',
                    f'{duration:g}',
                    *sets,
                    '--json',
                ]
            )
        out = f'runs/{self.name}.mcap'
        run = [
            'scripts/ucm',
            'run',
            self.scenario,
            '--mode',
            'embedded',
            '--duration',
            f'{duration:g}',
            *sets,
            '--out',
            out,
        ]
        return f'{shlex.join(run)} && scripts/ucm analyze {out} --json'


@dataclass(frozen=True)
class Row:
    """One number of the report.

    ``value``: the key of the example's numbers, ``key[i]`` for an element of a list; for a
    row over two examples (``other``), ``ratio`` divides this example's value by the other's
    and ``tip_difference`` is max |tip − other's tip| over the common record instants.
    ``check``: ``('abs', tol)`` |ucm − ref| ≤ tol; ``('rel', tol)`` relative; ``('below',
    bound)`` / ``('above', bound)``; ``('never',)`` the time is never reached (None).
    """

    example: str
    quantity: str
    unit: str
    value: str
    reference: float | str
    where: str
    source: str  # 'thesis' or 'spec'
    check: tuple
    why: str
    not_reproducible: str = ''
    full_only: bool = False
    other: str = ''
    combine: str = ''  # '', 'ratio' or 'tip_difference'


#: the plant plots shown for a lattice run (Ex. 2 has its overlay instead)
LATTICE_PLOTS = ('energy.png', 'control.png', 'spacetime.png')


def _lattice(name, title, full, quick, cost, record=LATTICE_RECORD, plots=LATTICE_PLOTS):
    return Example(
        name,
        'lattice',
        title,
        name,
        full,
        quick,
        overrides=(('run.record_period', record),),
        cost=cost,
        plots=plots,
    )


def _gyro(name, title, scenario, full, quick, **kw) -> Example:
    return Example(
        name, 'gyros', title, scenario, full, quick, plots=('phase.png', 'sync_error.png'), **kw
    )


def _beam(name, title, scenario, full, quick, cost, overrides=(), plots=('shapes.png', 'tip.png')):
    return Example(
        name,
        'beam',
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
    # -- lattice, thesis ch. 3, Table 3.1 ------------------------------------------------
    _lattice(
        'ex1_homogeneous',
        'Ex. 1, homogeneous Toda lattice, raise to 150',
        500,
        25,
        30,
        record=0.01,
    ),
    _lattice('ex1_inhomogeneous', 'Ex. 1, random Toda lattice (seed 17711)', 500, 25, 30),
    _lattice('ex2a_m1', 'Ex. 2 (a), actuator {m1}', 400, None, 30, plots=()),
    _lattice('ex2b_m75_m76', 'Ex. 2 (b), actuators {m75, m76}', 400, 60, 30, plots=()),
    _lattice('ex2c_m50_m51', 'Ex. 2 (c), actuators {m50, m51}', 400, 70, 30, plots=()),
    _lattice('ex2d_every10th', 'Ex. 2 (d), every 10th mass', 400, 50, 30, plots=()),
    _lattice('ex2e_every5th', 'Ex. 2 (e), every 5th mass', 400, 30, 30, plots=()),
    _lattice(
        'ex3_homogeneous', 'Ex. 3, homogeneous fixed-free lattice, lower to 100', 1000, 60, 60
    ),
    _lattice(
        'ex3_inhomogeneous', 'Ex. 3, random fixed-free lattice, lower to 100', 1000, None, 60
    ),
    _lattice(
        'ex4_random_state',
        'Ex. 4, random state, lower to 250 at m101',
        750,
        10,
        50,
        plots=('energy.png',),
    ),
    _lattice('ex5_fpu', 'Ex. 5, FPU-β lattice, α0 = 0.1', 150, 20, 15),
    _lattice(
        'ex5_fpu_slow', 'Ex. 5, FPU-β lattice, α0 = 0.005', 150, 70, 15, plots=('energy.png',)
    ),
    _lattice('ex6_mixed', 'Ex. 6, random spring kinds, α0 = 0.1', 150, 70, 15),
    _lattice(
        'ex6_mixed_slow',
        'Ex. 6, random spring kinds, α0 = 0.005',
        150,
        None,
        15,
        plots=('energy.png',),
    ),
    Example(
        'appf_counterexample',
        'lattice',
        'App. F, 3 masses actuated at m2 only',
        'appf_counterexample',
        50,
        50,
        probes=(('energy_change',),),
        plots=('energy.png',),
        cost=2,
    ),
    Example(
        'appf_valid',
        'lattice',
        'App. F, the same start actuated at m1',
        'appf_valid',
        50,
        50,
        plots=('energy.png',),
        cost=2,
    ),
    # -- gyroscopes, thesis ch. 4, Tables 4.1-4.3 ----------------------------------------
    _gyro(
        'gyro_ex1',
        'Ex. 1, sine chain (Table 4.1)',
        'gyro_ex1_sine_chain',
        200,
        200,
        probes=(('sync_error_at', 10.0),),
        cost=15,
    ),
    _gyro(
        'gyro_ex2',
        'Ex. 2, incidence coupling (Table 4.2)',
        'gyro_ex2_incidence',
        200,
        200,
        probes=(('sync_error_at', 10.0),),
        cost=15,
    ),
    _gyro(
        'gyro_ex3',
        'Ex. 3, Toda chain, non-sleeping (Table 4.3)',
        'gyro_ex3_toda_nonsleeping',
        100,
        100,
        probes=(('sync_error_at', 10.0), ('theta_range',)),
        cost=10,
    ),
    Example(
        'lyap_4_1',
        'gyros',
        'Lyapunov spectra, Table 4.1 gyros',
        'gyro_ex1_sine_chain',
        1000,
        1000,
        kind='lyapunov',
        cost=30,
    ),
    Example(
        'lyap_4_2',
        'gyros',
        'Lyapunov spectra, Table 4.2 gyros',
        'gyro_ex2_incidence',
        1000,
        1000,
        kind='lyapunov',
        cost=5,
    ),
    Example(
        'lyap_4_3',
        'gyros',
        'Lyapunov spectra, Table 4.3 gyros',
        'gyro_ex3_toda_nonsleeping',
        1000,
        1000,
        kind='lyapunov',
        cost=10,
    ),
    # -- beam, thesis ch. 5 (free fall) and ch. 6 (control) ------------------------------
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
        'beam',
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
        'beam',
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
        'beam',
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
        'beam',
        'Ch. 6 Ex. 4, tip spirals onto the circle',
        'beam_ctrl_ex4_circle_smooth',
        0.5,
        None,
        probes=(('max_phi',), ('phi_at', 0.5), ('tip_on_circle_from', 0.05, 0.01)),
        plots=_CIRCLE,
        cost=700,
    ),
)

# -- the rows ---------------------------------------------------------------------------
T31 = 'thesis Table 3.1 and Sec. 3.6'
GRID = "the record grid (0.01 or 0.05 s) and the spec's own grid"
RANDOM = 'a random lattice: the thesis gives no seed or draw order (spec §2.8)'
CHAOTIC = (
    'chaotic before the control acts: round-off grows exponentially, so the seconds '
    "differ between any two integrations (docs/reproduction.md); the spec's run is "
    'another realisation'
)
LYAP_TOL = 'spec §5.4: chaotic finite-time statistics, each exponent within ±0.04'


def _times(example, spec_onset, spec_1pct, spec_0p1pct, tol=0.05, full_only=False):
    """The control onset and the 1 % / 0.1 % settling times against the spec's run."""
    why = f'±{tol:g} s: {GRID}'
    out = []
    for value, quantity, ref in (
        ('control_onset_s', 'control onset, max |F_C| > 1 N', spec_onset),
        ('t_reach_1pct_s', '|H − H*| within 1 % of H* from', spec_1pct),
        ('t_reach_0p1pct_s', '|H − H*| within 0.1 % of H* from', spec_0p1pct),
    ):
        if ref is not None:
            out.append(
                Row(
                    example,
                    quantity,
                    's',
                    value,
                    ref,
                    'spec §5.2-5.3 (its run)',
                    'spec',
                    ('abs', tol),
                    why,
                    full_only=full_only,
                )
            )
    return out


def _h0(example, ref, where, source='thesis', tol=0.005, why='printed to two decimals', nr=''):
    return Row(
        example,
        'initial energy H0',
        'J',
        'H0_J',
        ref,
        where,
        source,
        ('abs', tol),
        why,
        not_reproducible=nr,
    )


def _spectrum(example, system, label, refs, tol, why, where, source='thesis', nr=''):
    """One row per exponent of `system` (``master`` or ``slaves (uncontrolled)``)."""
    return [
        Row(
            example,
            f'{label} λ{i + 1}',
            '1/s',
            f'{system}.exponents[{i}]',
            ref,
            where,
            source,
            ('abs', tol),
            why,
            not_reproducible=nr,
        )
        for i, ref in enumerate(refs)
    ]


def _sync_errors(example, refs):
    return [
        Row(
            example,
            f'|e_{i + 1}(10 s)| = |θ_m − θ_{i + 1}|',
            'rad',
            f'sync_error_at_10_s_rad[{i}]',
            ref,
            'spec §5.5 (the analytic e(t) of §3.5)',
            'spec',
            ('abs', 1e-6),
            'spec §5.5: the analytic value, tolerance 1e-6',
        )
        for i, ref in enumerate(refs)
    ]


def _sync_floor(example):
    return [
        Row(
            example,
            'max |e_i| over [60 s, T]',
            'rad',
            'max_sync_error_after_60s_rad',
            '≈ 1e-13',
            'thesis Sec. 4.3.1.1, Fig. 4.8',
            'thesis',
            ('below', 1e-12),
            'the analytic decay e^{−30} ≈ 9e-14 at 60 s (spec §5.5); 1e-12 leaves room for '
            'round-off only',
        ),
        Row(
            example,
            'max |e_i| at the end of the run',
            'rad',
            'sync_error_final_max_rad',
            '< 1e-12',
            'spec §5.5 (|e(100)| 1e-16 … 5e-16)',
            'spec',
            ('below', 1e-12),
            'round-off: the analytic envelope e^{−50} ≈ 2e-22',
        ),
    ]


ROWS: tuple[Row, ...] = (
    # -- Ex. 1 ---------------------------------------------------------------------------
    _h0('ex1_homogeneous', 36.27, f'{T31}.1.1 (Ex. 1)'),
    _h0('ex1_homogeneous', 36.27065, 'spec §5.1', 'spec', 1e-4, 'spec §5.1: 1e-4 absolute'),
    Row(
        'ex1_homogeneous',
        'control onset, max |F_C| > 1 N',
        's',
        'control_onset_s',
        9.0,
        'thesis Sec. 3.6.1.1 ("at around 9 seconds"), Fig. 3.11',
        'thesis',
        ('abs', 0.5),
        '"around 9 s", read off Fig. 3.11',
    ),
    *_times('ex1_homogeneous', 8.56, 9.22, 9.45),
    Row(
        'ex1_homogeneous',
        'peak |F_C|',
        'N',
        'peak_control_N',
        52.87,
        'spec §5.2',
        'spec',
        ('abs', 0.1),
        'spec §5.2: ±0.1',
    ),
    Row(
        'ex1_homogeneous',
        'max |H − H*| over the last 10 % of the run',
        'J',
        'max_energy_error_last_10pct_J',
        '< 1e-5 (4.5e-7 over [400, 500] s)',
        'spec §5.2 (thesis Fig. 3.12, bottom: "commensurate with the tolerance")',
        'spec',
        ('below', 1e-5),
        "spec §5.2; needs the thesis's 500 s horizon",
        full_only=True,
    ),
    _h0(
        'ex1_inhomogeneous',
        83.58,
        f'{T31}.1.1 (Ex. 1, random lattice)',
        why='printed to two decimals; seed 17711 is a draw that gives it (spec §5.3)',
    ),
    Row(
        'ex1_inhomogeneous',
        'control onset, max |F_C| > 1 N',
        's',
        'control_onset_s',
        11.0,
        'thesis Sec. 3.6.1.1 ("at around 11 seconds"), Fig. 3.11',
        'thesis',
        ('abs', 0.5),
        '"around 11 s", read off Fig. 3.11',
    ),
    *_times('ex1_inhomogeneous', 11.16, 12.15, 12.41),
    # -- Ex. 2 (α0 = 0.01, the seed-17711 lattice) -----------------------------------------
    *_times('ex2a_m1', None, 96.4, 187.8, tol=0.1),
    *_times('ex2b_m75_m76', None, 36.5, 48.9, tol=0.1),
    *_times('ex2c_m50_m51', None, 15.5, 56.6, tol=0.1),
    *_times('ex2d_every10th', None, 18.8, 36.2, tol=0.1),
    *_times('ex2e_every5th', None, 11.3, 18.6, tol=0.1),
    Row(
        'ex2c_m50_m51',
        '0.1 % time, (c) {m50, m51} / (e) every 5th',
        '1',
        't_reach_0p1pct_s',
        3.1,
        'thesis Sec. 3.6.1.1, Fig. 3.13 (≈ 140 s / ≈ 45 s)',
        'thesis',
        ('abs', 0.3),
        'times read off Fig. 3.13 of another random lattice: the ratio is what carries over',
        other='ex2e_every5th',
        combine='ratio',
    ),
    Row(
        'ex2d_every10th',
        '0.1 % time, (d) every 10th / (e) every 5th',
        '1',
        't_reach_0p1pct_s',
        1.8,
        'thesis Sec. 3.6.1.1, Fig. 3.13 (≈ 80 s / ≈ 45 s)',
        'thesis',
        ('abs', 0.3),
        'times read off Fig. 3.13 of another random lattice: the ratio is what carries over',
        other='ex2e_every5th',
        combine='ratio',
    ),
    Row(
        'ex2b_m75_m76',
        '0.1 % time, (b) {m75, m76} / (a) {m1}',
        '1',
        't_reach_0p1pct_s',
        '> 1 ((b) the slowest)',
        'thesis Sec. 3.6.1.1, Fig. 3.13',
        'thesis',
        ('above', 1.0),
        "the thesis's ordering",
        other='ex2a_m1',
        combine='ratio',
        not_reproducible='(a) {m1} is the slowest in both seeded realisations of the spec '
        "(§5.3) and here; the thesis's draw is unknown",
    ),
    # -- Ex. 3-4 (fixed-free, lowering) ----------------------------------------------------
    _h0('ex3_homogeneous', 149.44, f'{T31}.1.2 (Ex. 3)'),
    *_times('ex3_homogeneous', 8.66, 44.82, 45.07),
    Row(
        'ex3_homogeneous',
        '1 % time, lowering (Ex. 3) / raising (Ex. 1)',
        '1',
        't_reach_1pct_s',
        '> 1 (lowering takes longer)',
        'thesis Sec. 3.6.1.2',
        'thesis',
        ('above', 1.0),
        "the thesis's claim",
        other='ex1_homogeneous',
        combine='ratio',
    ),
    Row(
        'ex3_homogeneous',
        'max |H − H*| over the last 10 % of the run',
        'J',
        'max_energy_error_last_10pct_J',
        '< 1e-5',
        'spec §5.3 (end error 1.9e-9)',
        'spec',
        ('below', 1e-5),
        'the integration tolerance; needs the 1000 s horizon',
        full_only=True,
    ),
    _h0('ex3_inhomogeneous', 149.90, f'{T31}.1.2 (Ex. 3, random lattice)', nr=RANDOM),
    _h0(
        'ex4_random_state',
        341.47,
        f'{T31}.1.2 (Ex. 4)',
        nr=f'{RANDOM}; 341.47 is the 1.3 % quantile of the stated distribution',
    ),
    _h0(
        'ex4_random_state',
        508.10220,
        'spec §5.3 (seed 12345)',
        'spec',
        1e-4,
        "the spec's seeded draw; 1e-4 as §5.1",
    ),
    Row(
        'ex4_random_state',
        'control onset, max |F_C| > 1 N',
        's',
        'control_onset_s',
        0.0,
        'thesis Sec. 3.6.1.2 (Ex. 4: "acts from t = 0")',
        'thesis',
        ('abs', 0.05),
        'one record period',
    ),
    *(
        Row(
            'ex4_random_state',
            quantity,
            's',
            key,
            ref,
            'spec §5.3 (seed 12345)',
            'spec',
            ('abs', 0.5),
            'as the other lattice times',
            not_reproducible=CHAOTIC,
            full_only=True,
        )
        for quantity, key, ref in (
            ('|H − H*| within 1 % of H* from', 't_reach_1pct_s', 448.4),
            ('|H − H*| within 0.1 % of H* from', 't_reach_0p1pct_s', 488.5),
        )
    ),
    # -- Ex. 5-6 ---------------------------------------------------------------------------
    _h0('ex5_fpu', 12.0, f'{T31}.2.1 (Ex. 5)', tol=1e-4, why='exact: 2 (2 + 4) = 12'),
    Row(
        'ex5_fpu',
        'control onset, max |F_C| > 1 N',
        's',
        'control_onset_s',
        8.6,
        'thesis Sec. 3.6.2.1 ("≈ 8.6 s")',
        'thesis',
        ('abs', 0.5),
        'read off a plot',
    ),
    *_times('ex5_fpu', 8.66, 9.24, 9.54),
    Row(
        'ex5_fpu',
        'max |H − H*| over the last 10 % of the run',
        'J',
        'max_energy_error_last_10pct_J',
        '< 1e-5',
        'spec §5.3 (end error 5.0e-8)',
        'spec',
        ('below', 1e-5),
        'the integration tolerance; needs the 150 s horizon',
        full_only=True,
    ),
    *_times('ex5_fpu_slow', 48.2, 59.49, 62.25, tol=0.1),
    _h0('ex6_mixed', 28.4, f'{T31}.2.2 (Ex. 6)', nr=RANDOM),
    _h0(
        'ex6_mixed',
        71.519,
        'spec §5.3 (seed 12345)',
        'spec',
        1e-3,
        "the spec's seeded draw, printed to 3 decimals",
    ),
    Row(
        'ex6_mixed',
        'control onset, max |F_C| > 1 N',
        's',
        'control_onset_s',
        59.0,
        'thesis Sec. 3.6.2.2 ("at around 59 seconds")',
        'thesis',
        ('abs', 0.5),
        'read off Fig. 3.23',
        not_reproducible=f'{RANDOM}, and {CHAOTIC}',
    ),
    Row(
        'ex6_mixed',
        'control onset, max |F_C| > 1 N',
        's',
        'control_onset_s',
        62.9,
        'spec §5.3 (seed 12345)',
        'spec',
        ('abs', 0.05),
        GRID,
        not_reproducible=CHAOTIC,
    ),
    Row(
        'ex6_mixed_slow',
        'control onset, max |F_C| > 1 N',
        's',
        'control_onset_s',
        96.4,
        'spec §5.3 (seed 12345, α0 = 0.005)',
        'spec',
        ('abs', 0.05),
        GRID,
        not_reproducible=CHAOTIC,
    ),
    Row(
        'ex6_mixed_slow',
        '|H − H*| within 1 % of H* from',
        's',
        't_reach_1pct_s',
        'not by 150 s',
        'spec §5.3 (|H − 150| = 1.72 at 150 s)',
        'spec',
        ('never',),
        "the slow law has not converged by the thesis's 150 s",
    ),
    # -- App. F ----------------------------------------------------------------------------
    Row(
        'appf_counterexample',
        'peak |F_C|',
        'N',
        'peak_control_N',
        '0 (F_C ≡ 0 on Q)',
        'thesis App. F (eq. F.4); spec §2.6',
        'thesis',
        ('below', 1e-12),
        'the antisymmetric mode is invariant and the law is zero on it',
    ),
    Row(
        'appf_counterexample',
        'max |H(t) − H(0)| over 50 s',
        'J',
        'max_abs_H_minus_H0_J',
        "H never moves (≤ 1e-11 in the spec's run)",
        'spec §5.1 (thesis App. F)',
        'spec',
        ('below', 1e-7),
        "no control acts (row above): what moves is the integrator's energy "
        'error (DOP853, rtol 1e-10, over 50 s), not the law',
    ),
    Row(
        'appf_valid',
        'H(50 s)',
        'J',
        'H_end_J',
        2.22202,
        'spec §5.1 (H(50)/H* = 1 − 2e-13)',
        'spec',
        ('rel', 1e-9),
        'converged to the integration tolerance',
    ),
    # -- gyroscopes: synchronisation (spec §5.5) --------------------------------------------
    *_sync_errors('gyro_ex1', (0.011885, 0.010626, 0.011885, 0.010319)),
    Row(
        'gyro_ex1',
        'slowest slave |e| < 1e-6 for good from',
        's',
        'sync_time_max_s',
        '< 10 s',
        'thesis Fig. 4.6 caption ("less than 10 seconds")',
        'thesis',
        ('below', 10.0),
        "the thesis's claim",
        not_reproducible='read off a plot, where 1e-2 rad is invisible: with c = 1, k = 2 the '
        'error decays as e^{−t/2}, so |e| < 1e-6 cannot come before ≈ 28 s (docs/gyros.md)',
    ),
    *_sync_floor('gyro_ex1'),
    Row(
        'gyro_ex1',
        'peak |F_c| over the slaves',
        'rad/s²',
        'peak_control_rad_s2',
        347.7,
        'spec §5.5 (master IC [−1, 0.5])',
        'spec',
        ('rel', 0.05),
        'spec §5.5: a rough check, ±5 %',
    ),
    *_sync_errors('gyro_ex2', (0.0, 0.001259, 0.011885, 0.001566, 0.006265)),
    *_sync_floor('gyro_ex2'),
    *_sync_errors('gyro_ex3', (0.001259, 0.0, 0.001566, 0.000307)),
    *_sync_floor('gyro_ex3'),
    Row(
        'gyro_ex3',
        'peak |F_c| over the slaves',
        'rad/s²',
        'peak_control_rad_s2',
        87.2,
        'spec §5.5 (at 6.62 s)',
        'spec',
        ('rel', 0.05),
        'spec §5.5: a rough check, ±5 %',
    ),
    Row(
        'gyro_ex3',
        'smallest θ of any gyro',
        'rad',
        'theta_min_rad',
        0.34,
        'spec §5.5',
        'spec',
        ('abs', 0.01),
        'printed to two decimals',
    ),
    Row(
        'gyro_ex3',
        'largest θ of any gyro',
        'rad',
        'theta_max_rad',
        2.52,
        'spec §5.5',
        'spec',
        ('abs', 0.01),
        'printed to two decimals',
    ),
    # -- gyroscopes: Lyapunov spectra (thesis Tables 4.1-4.3, signs per spec §3.7) ----------
    *_spectrum(
        'lyap_4_1',
        'master',
        'master 4.1',
        (-0.179707, -0.500232),
        1e-3,
        'spec §5.4: ±1e-3 for this protocol (periodic master)',
        'thesis Sec. 4.3.1.1, l_m (signs: spec §3.7)',
    ),
    *_spectrum(
        'lyap_4_1',
        'slaves (uncontrolled)',
        'slaves 4.1',
        (0.121455, 0.066865, -0.039699, -0.253232, -0.568669, -0.645423, -0.728986, -0.777867),
        0.04,
        LYAP_TOL,
        'thesis Sec. 4.3.1.1 (signs: spec §3.7)',
    ),
    *_spectrum(
        'lyap_4_2',
        'master',
        'master 4.2',
        (0.206668, -0.896620),
        0.02,
        'spec §5.4: λ1 ∈ [0.185, 0.225], λ2 ∈ [−0.92, −0.88] (chaotic master)',
        'thesis Sec. 4.3.1.2, l_m (signs: spec §3.7)',
    ),
    *_spectrum(
        'lyap_4_2',
        'slaves (uncontrolled)',
        'slaves 4.2',
        (
            0.08267,
            0.05103,
            0.00752,
            -0.07520,
            -0.42477,
            -0.48301,
            -0.52319,
            -0.64614,
            -0.72396,
            -0.78758,
        ),
        0.04,
        LYAP_TOL + ' (λ3 printed ±0.00752: sign lost)',
        'thesis Sec. 4.3.1.2 (signs: spec §3.7)',
    ),
    *_spectrum(
        'lyap_4_3',
        'master',
        'master 4.3',
        (-0.223403, -0.226832),
        1e-3,
        'periodic master: ±1e-3 as Table 4.1',
        'thesis Sec. 4.3.2.1, l_m',
        nr='with the printed P_m the master has a unique periodic attractor with '
        'λ1 + λ2 ≤ −0.45 (spec §4 #17): a typo in P_m or l_m',
    ),
    *_spectrum(
        'lyap_4_3',
        'master',
        'master 4.3',
        (-0.5427, -0.5453),
        1e-3,
        'spec §5.4: the unique periodic attractor, ±1e-3',
        'spec §5.4 (its run)',
        source='spec',
    ),
    *_spectrum(
        'lyap_4_3',
        'slaves (uncontrolled)',
        'slaves 4.3',
        (0.107805, 0.015994, -0.121534, -0.634956, -1.390733, -1.850994, -1.881298, -1.976043),
        0.04,
        LYAP_TOL,
        'thesis Sec. 4.3.2.1 (signs: spec §3.7)',
    ),
    *(
        Row(
            name,
            f'Σλ − time average of div f, {system}',
            '1/s',
            f'{system}.divergence_error',
            '0 (Liouville)',
            'spec §3.7',
            'spec',
            ('below', 1e-8),
            'independent of the QR details; the integration tolerance',
        )
        for name in ('lyap_4_1', 'lyap_4_2', 'lyap_4_3')
        for system in ('master', 'slaves (uncontrolled)')
    ),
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
