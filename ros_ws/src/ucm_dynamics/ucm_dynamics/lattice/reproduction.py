"""The lattice's part of ``ucm reproduce`` (`ucm_dynamics.reproduction`): Mylapilli 2015
ch. 3 (Table 3.1, Secs. 3.6.1-3.6.2, App. F) re-run, one row per number; the spec's places
are those of docs/spec/lattice_and_gyros.md.
"""

from __future__ import annotations

import numpy as np

from ucm_dynamics import reproduction as rp
from ucm_dynamics.reproduction import Example, Reproduction, Row

#: the lattice runs' record period [s] (docs/reproduction.md: times carry ± this)
LATTICE_RECORD = 0.05

#: the plant plots shown for a lattice run (Ex. 2 has its overlay instead)
LATTICE_PLOTS = ('energy.png', 'control.png', 'spacetime.png')


def _lattice(name, title, full, quick, cost, record=LATTICE_RECORD, plots=LATTICE_PLOTS):
    return Example(
        name,
        title,
        name,
        full,
        quick,
        overrides=(('run.record_period', record),),
        cost=cost,
        plots=plots,
    )


EXAMPLES: tuple[Example, ...] = (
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
        'App. F, the same start actuated at m1',
        'appf_valid',
        50,
        50,
        plots=('energy.png',),
        cost=2,
    ),
)

T31 = 'thesis Table 3.1 and Sec. 3.6'
GRID = "the record grid (0.01 or 0.05 s) and the spec's own grid"
RANDOM = 'a random lattice: the thesis gives no seed or draw order (spec §2.8)'
CHAOTIC = (
    'chaotic before the control acts: round-off grows exponentially, so the seconds '
    "differ between any two integrations (docs/reproduction.md); the spec's run is "
    'another realisation'
)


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
)


def energy_change(rec) -> dict:
    """max |H(t) − H(0)| [J]: a control that must not act (App. F)."""
    h = rec.energy['total']
    return {'max_abs_H_minus_H0_J': float(np.max(np.abs(h - h[0])))}


def series(rec) -> dict:
    """The energy and its target over the run (``energy``: [t, H, H*])."""
    out: dict = {}
    if 'total' in rec.energy:
        target = rec.energy.get('target', np.full(rec.energy_t.size, np.nan))
        out['energy'] = rp.thin(rec.energy_t, rec.energy['total'], target)
    return out


_BY_NAME = {e.name: e for e in EXAMPLES}


def _energy(outcomes: dict[str, rp.Outcome], quick: bool) -> rp.Overlay | None:
    names = [n for n in ('ex1_homogeneous', 'ex1_inhomogeneous') if n in outcomes]
    runs = [n for n in names if 'energy' in outcomes[n].series]
    if not runs:
        return None
    plt = rp.pyplot()
    fig, axes = plt.subplots(1, len(runs), figsize=(5.5 * len(runs), 4), squeeze=False)
    for ax, name in zip(axes[0], runs, strict=True):
        t, h, target = (np.asarray(c) for c in outcomes[name].series['energy'])
        early = t <= 25.0
        ax.plot(t[early], h[early], label='ucm H(t)')
        ax.plot(t[early], target[early], 'k--', lw=0.8, label='H* = 150 J')
        onset = rp.thesis_reference(ROWS, name, 'control_onset_s')
        if onset is not None:
            ax.axvline(onset, color='tab:red', ls=':', label=f'thesis: control from ≈ {onset:g} s')
        ax.set_xlabel('t [s]')
        ax.set_ylabel('H [J]')
        ax.set_title(_BY_NAME[name].title, fontsize=9)
        ax.legend(fontsize=8)
    commands = '; '.join(_BY_NAME[n].command_in(quick) for n in runs)
    caption = (
        "Ex. 1 energy over 0-25 s, ucm (solid) with the thesis's onset reading "
        f'(Sec. 3.6.1.1, thesis Fig. 3.12). Scenarios {", ".join(runs)}: `{commands}`'
    )
    return rp.Overlay('lattice_ex1_energy.png', fig, caption)


EX2 = (
    ('ex2a_m1', '(a) {m1}', None),
    ('ex2b_m75_m76', '(b) {m75, m76}', None),
    ('ex2c_m50_m51', '(c) {m50, m51}', 140.0),
    ('ex2d_every10th', '(d) every 10th', 80.0),
    ('ex2e_every5th', '(e) every 5th', 45.0),
)


def _ex2(outcomes: dict[str, rp.Outcome], quick: bool) -> rp.Overlay | None:
    runs = [(n, label, ref) for n, label, ref in EX2 if 'energy' in rp.series_of(outcomes, n)]
    if not runs:
        return None
    plt = rp.pyplot()
    fig, (ax, err_ax) = plt.subplots(1, 2, figsize=(11, 4))
    for k, (name, label, ref) in enumerate(runs):
        t, h, target = (np.asarray(c) for c in outcomes[name].series['energy'])
        color = f'C{k}'
        ax.plot(t, h, color=color, lw=1.0, label=f'ucm {label}')
        error = np.abs(h - target) / target
        err_ax.semilogy(t, np.where(error > 0, error, np.nan), color=color, lw=0.8, label=label)
        if ref is not None:
            ax.axvline(ref, color=color, ls=':', lw=1.0)
    ax.axhline(150.0, color='k', ls='--', lw=0.8)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('H [J]')
    ax.set_title("energy; dotted: thesis's times to H* (≈ 140, 80, 45 s)", fontsize=9)
    ax.legend(fontsize=7)
    err_ax.axhline(1e-3, color='k', ls=':', lw=0.8)
    err_ax.set_xlabel('t [s]')
    err_ax.set_ylabel('|H − H*| / H*')
    err_ax.set_title('relative energy error (0.1 % dotted)', fontsize=9)
    commands = '; '.join(_BY_NAME[n].command_in(quick) for n, _, _ in runs)
    caption = (
        'Ex. 2, the five actuator sets on the seed-17711 random Toda lattice (α0 = 0.01), '
        'against thesis Fig. 3.13 (its times marked; a different random lattice, so the ratios '
        f'are what carry over). Commands: `{commands}`'
    )
    return rp.Overlay('lattice_ex2_actuators.png', fig, caption)


REPRODUCTION = Reproduction(
    title='Lattice energy control (thesis ch. 3)',
    examples=EXAMPLES,
    rows=ROWS,
    probes={'energy_change': energy_change},
    series=series,
    plot_figures={
        'energy.png': 'thesis Fig. 3.12 (energy) / 3.14-3.23',
        'control.png': 'thesis Fig. 3.11 (control forces)',
        'spacetime.png': 'thesis Figs. 3.9-3.10 (the wave field in space and time)',
    },
    overlays=(_energy, _ex2),
)
