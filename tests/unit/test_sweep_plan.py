"""The plan and the table of ``ucm sweep`` without a cluster (`ucm_bringup.sweep`): the points
of a grid and of a seeded draw, the plan's round trip through sweep.yaml, the rows file and
the table's parquet and netCDF forms, the maps."""

from __future__ import annotations

import numpy as np
import pytest

from ucm_bringup import sweep, sweep_maps

#: two keys, one of them lists
GRID = ['control.alpha0=0.05,0.1', 'control.actuators=[75,76],[1,2],[50]']


def test_grid_is_the_cartesian_product_in_c_order():
    plan = sweep.make_plan('ex1_homogeneous', GRID)
    assert plan.keys == ('control.alpha0', 'control.actuators')
    assert plan.points[:4] == (
        {'control.alpha0': 0.05, 'control.actuators': [75, 76]},
        {'control.alpha0': 0.05, 'control.actuators': [1, 2]},
        {'control.alpha0': 0.05, 'control.actuators': [50]},
        {'control.alpha0': 0.1, 'control.actuators': [75, 76]},
    )
    assert len(plan.points) == 6


def test_random_points_are_drawn_from_the_seed_and_integers_for_an_int_field():
    args = dict(random=['integrator.dt=1e-6:3e-6', 'beam.n_elements=2:9'], samples=5)
    plan = sweep.make_plan('beam_8_verlet', **args, seed=7)
    again = sweep.make_plan('beam_8_verlet', **args, seed=7)
    other = sweep.make_plan('beam_8_verlet', **args, seed=8)
    assert plan.points == again.points != other.points
    assert plan.seed == 7
    dts = [p['integrator.dt'] for p in plan.points]
    elements = [p['beam.n_elements'] for p in plan.points]
    assert all(1e-6 <= dt < 3e-6 for dt in dts)
    assert all(isinstance(n, int) and 2 <= n <= 9 for n in elements)
    drawn = sweep.make_plan('beam_8_verlet', **args)  # no seed: a new one, recorded
    assert isinstance(drawn.seed, int)
    assert sweep.make_plan('beam_8_verlet', **args, seed=drawn.seed).points == drawn.points


def test_the_plan_round_trips_through_its_yaml(tmp_path):
    plan = sweep.make_plan('ex1_homogeneous', random=['control.alpha0=0.05:0.5'], samples=3,
                           sets=['control.h_star=120'], duration=2.0)  # fmt: skip
    sweep.start(plan, tmp_path, force=False)
    loaded = sweep.load_plan(tmp_path)
    assert loaded == plan and loaded.same_sweep(plan)
    assert loaded.overrides(1) == {
        'control.h_star': 120,
        'run.duration': 2.0,
        'control.alpha0': plan.points[1]['control.alpha0'],
    }


def test_rows_file_keeps_the_last_row_of_a_point_and_skips_a_cut_line(tmp_path):
    sweep.append_row(tmp_path, 0, sweep.lost_row(RuntimeError('gone')))
    sweep.append_row(tmp_path, 0, {'status': 'ok', 'x': 0.1 + 0.2})
    with open(tmp_path / sweep.POINTS_FILE, 'a') as file:
        file.write('{"point": 1, "sta')
    sweep.end_line(tmp_path)
    sweep.append_row(tmp_path, 2, {'status': 'failed', 'x': float('nan')})
    rows = sweep.read_rows(tmp_path)
    assert sorted(rows) == [0, 2]
    assert rows[0] == {'status': 'ok', 'x': 0.1 + 0.2}  # the very bits
    assert np.isnan(rows[2]['x'])


def _rows(n: int) -> dict[int, dict]:
    """Rows as `run_point` gives them: a list metric, a null, a failed point."""
    rows = {}
    for i in range(n):
        rows[i] = {'status': 'ok', 'error': '', 'wall_s': 0.1, 'worker': 'w',
                   'worker_rss_MB': 1.0, 'seed': 'none', 'samples': 10, 'peak': float(i),
                   'per_slave': [float(i), None], 'never': None}  # fmt: skip
    rows[1] = {'status': 'failed', 'error': 'unstable', 'wall_s': 0.1, 'worker': 'w',
               'worker_rss_MB': 1.0}  # fmt: skip
    return rows


def test_a_grid_table_has_the_keys_as_dimensions(tmp_path):
    import xarray as xr

    plan = sweep.make_plan('ex1_homogeneous', GRID)
    sweep.start(plan, tmp_path, force=False)
    for index, row in _rows(6).items():
        sweep.append_row(tmp_path, index, row)
    written = sweep.write_results(plan, tmp_path)
    assert [p.name for p in written] == [sweep.RESULTS_PARQUET, sweep.RESULTS_NC]
    frame = sweep.read_results(tmp_path)
    assert list(frame.columns[:4]) == ['point', 'control.alpha0', 'control.actuators', 'status']
    assert frame['control.actuators'].tolist()[:3] == ['[75, 76]', '[1, 2]', '[50]']
    assert frame['status'].tolist()[1] == 'failed' and np.isnan(frame['peak'][1])
    with xr.open_dataset(tmp_path / sweep.RESULTS_NC, engine='scipy') as ds:
        assert ds['peak'].dims == ('control.alpha0', 'control.actuators')
        assert ds['per_slave'].dims == ('control.alpha0', 'control.actuators', 'per_slave_index')
        assert ds['peak'].values[1, 2] == 5.0
        assert list(ds['control.actuators'].values) == ['[75, 76]', '[1, 2]', '[50]']


def test_a_random_table_has_a_point_dimension_and_its_seed(tmp_path):
    import xarray as xr

    plan = sweep.make_plan('ex1_homogeneous', random=['control.alpha0=0.05:0.5'], samples=4,
                           seed=3)  # fmt: skip
    sweep.start(plan, tmp_path, force=False)
    for index, row in _rows(3).items():
        sweep.append_row(tmp_path, index, row)
    assert sweep.write_results(plan, tmp_path) is None  # point 3 has no row yet
    assert sweep.pending(plan, tmp_path) == [3]
    sweep.append_row(tmp_path, 3, _rows(4)[3])
    sweep.write_results(plan, tmp_path)
    with xr.open_dataset(tmp_path / sweep.RESULTS_NC, engine='scipy') as ds:
        assert ds['peak'].dims == ('point',) and ds.attrs['seed'] == 3
        assert np.array_equal(ds['control.alpha0'].values,
                              [p['control.alpha0'] for p in plan.points])  # fmt: skip


def test_maps_of_one_key_of_pairs_and_of_two_keys(tmp_path):
    pairs = sweep.make_plan('ex2a_m1', ['control.actuators=[1,11],[1,21],[11,21]'])
    grid = sweep.make_plan('ex1_homogeneous', ['control.alpha0=0.05,0.1', 'control.h_star=1,2,3'])
    for name, plan in (('pairs', pairs), ('grid', grid)):
        directory = tmp_path / name
        sweep.start(plan, directory, force=False)
        for index, row in _rows(len(plan.points)).items():
            sweep.append_row(directory, index, row)
        sweep.write_results(plan, directory)
        written = sweep_maps.draw(directory)
        assert sorted(p.name for p in written) == ['peak.png', 'per_slave.png']


def test_start_refuses_a_directory_that_holds_other_files(tmp_path):
    (tmp_path / 'notes.txt').write_text('mine')
    plan = sweep.make_plan('ex1_homogeneous', ['control.alpha0=0.05'])
    with pytest.raises(ValueError, match='holds files and no sweep'):
        sweep.start(plan, tmp_path, force=True)
    assert (tmp_path / 'notes.txt').read_text() == 'mine'
