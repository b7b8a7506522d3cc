"""The gyroscopes' rows of ``ucm reproduce``: the synchronisation examples and Lyapunov
spectra of Mylapilli 2015 ch. 4 (Tables 4.1-4.3), each number against the thesis or
docs/spec/lattice_and_gyros.md (`ucm_dynamics.reproduction`).
"""

from __future__ import annotations

import numpy as np

from ucm_dynamics import reproduction as rp
from ucm_dynamics.reproduction import Example, Reproduction, Row


def _gyro(name, title, scenario, full, quick, **kw) -> Example:
    return Example(name, title, scenario, full, quick, plots=('phase.png', 'sync_error.png'), **kw)


EXAMPLES: tuple[Example, ...] = (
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
        'Lyapunov spectra, Table 4.1 gyros',
        'gyro_ex1_sine_chain',
        1000,
        1000,
        kind='lyapunov',
        cost=30,
    ),
    Example(
        'lyap_4_2',
        'Lyapunov spectra, Table 4.2 gyros',
        'gyro_ex2_incidence',
        1000,
        1000,
        kind='lyapunov',
        cost=5,
    ),
    Example(
        'lyap_4_3',
        'Lyapunov spectra, Table 4.3 gyros',
        'gyro_ex3_toda_nonsleeping',
        1000,
        1000,
        kind='lyapunov',
        cost=10,
    ),
)

LYAP_TOL = 'spec §5.4: chaotic finite-time statistics, each exponent within ±0.04'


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
)


def sync_error_at(rec, when: float) -> dict:
    """|e_i(when)| = |θ_m − θ_i| of each slave [rad] (spec §5.5)."""
    error = rp.constraint_error(rec)
    k = rp.sample_at(error.t, when)
    value = None if k is None else np.abs(error.position[k]).tolist()
    return {f'sync_error_at_{when:g}_s_rad': value}


def theta_range(rec) -> dict:
    """Smallest and largest nutation angle of any gyro over the run [rad]."""
    return {'theta_min_rad': float(rec.q.min()), 'theta_max_rad': float(rec.q.max())}


def series(rec) -> dict:
    """The synchronisation errors |e_i| over the run (``sync_error``: [t, |e_1|, ...])."""
    out: dict = {}
    if 'constraint_error' in rec.diagnostics:
        error = rec.diagnostics['constraint_error']
        out['sync_error'] = rp.thin(error.t, *np.abs(error.position).T)
    return out


_BY_NAME = {e.name: e for e in EXAMPLES}


def _lyapunov(outcomes: dict[str, rp.Outcome], quick: bool) -> rp.Overlay | None:
    tables = [n for n in ('lyap_4_1', 'lyap_4_2', 'lyap_4_3') if n in outcomes]
    tables = [n for n in tables if not outcomes[n].error]
    if not tables:
        return None
    plt = rp.pyplot()
    fig, axes = plt.subplots(1, len(tables), figsize=(5 * len(tables), 4), squeeze=False)
    for ax, name in zip(axes[0], tables, strict=True):
        key = 'slaves (uncontrolled).exponents'
        ours = np.asarray(outcomes[name].numbers[key])
        thesis = [r.reference for r in ROWS if r.example == name and r.source == 'thesis'
                  and r.value.startswith(key)]  # fmt: skip
        index = np.arange(1, ours.size + 1)
        ax.bar(index - 0.2, ours, 0.4, label='ucm')
        if len(thesis) == ours.size:
            ax.bar(index + 0.2, thesis, 0.4, label='thesis (signs: spec §3.7)')
        ax.axhline(0.0, color='k', lw=0.6)
        ax.set_xlabel('exponent i')
        ax.set_ylabel('λ_i [1/s]')
        ax.set_title(f'{_BY_NAME[name].title} (slaves)', fontsize=9)
        ax.legend(fontsize=8)
    commands = '; '.join(_BY_NAME[n].command_in(quick) for n in tables)
    caption = (f'Lyapunov spectra of the uncontrolled slave systems, ucm and the thesis '
               f'(Tables 4.1-4.3 sections), side by side. Commands: `{commands}`')  # fmt: skip
    return rp.Overlay('gyros_lyapunov.png', fig, caption)


REPRODUCTION = Reproduction(
    title='Gyroscope synchronisation and Lyapunov spectra (thesis ch. 4)',
    examples=EXAMPLES,
    rows=ROWS,
    probes={'sync_error_at': sync_error_at, 'theta_range': theta_range},
    series=series,
    plot_figures={
        'phase.png': 'thesis Figs. 4.7, 4.13, 4.19 (phase portraits)',
        'sync_error.png': 'thesis Figs. 4.8, 4.14, 4.20 (synchronisation errors)',
    },
    overlays=(_lyapunov,),
)
