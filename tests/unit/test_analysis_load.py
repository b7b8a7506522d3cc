"""`ucm_bringup.analysis.load(RUN)`: a recording's histories as an xarray Dataset with units
as attributes, the same numbers as `load_recording` (and ``ucm analyze --csv``)."""

from __future__ import annotations

import numpy as np
import pytest

from ucm_bringup import analysis
from ucm_bringup.embedded import run_embedded
from ucm_dynamics import scenarios


@pytest.fixture(scope='module')
def runs(tmp_path_factory) -> dict:
    out = {}
    for key, name, duration in (
        ('lattice', 'ex1_homogeneous', 0.5),
        ('beam', 'beam_ctrl_ex1_clamp_tip', 0.003),
    ):
        path = tmp_path_factory.mktemp(key) / 'run.mcap'
        run_embedded(scenarios.load(name), path, duration=duration)
        out[key] = path
    return out


def test_the_lattice_histories_with_their_units(runs):
    ds = analysis.load(runs['lattice'])
    rec = analysis.load_recording(runs['lattice'])
    assert ds.attrs['plant'] == 'lattice' and ds.attrs['scenario'] == 'ex1_homogeneous'
    assert list(ds['coordinate'].values) == rec.names
    np.testing.assert_array_equal(ds['t'].values, rec.t)
    for name in ('q', 'v', 'effort'):
        np.testing.assert_array_equal(ds[name].values, getattr(rec, name))
    assert (ds['q'].attrs['units'], ds['v'].attrs['units'], ds['effort'].attrs['units']) == (
        'm', 'm/s', 'N',
    )  # fmt: skip
    assert ds['t'].attrs['units'] == 's'
    assert ds['energy_total'].attrs['units'] == 'J'
    np.testing.assert_array_equal(ds['energy_total'].values, rec.energy['total'])
    assert ds['control'].attrs['units'] == 'N'
    assert list(ds['actuated'].values) == ['m75', 'm76']
    table = ds['q'].to_pandas()  # a pandas table, one column per mass
    assert table.shape == (rec.t.size, 101) and table.columns[0] == 'm1'


def test_mixed_coordinates_name_their_unit_each(runs):
    ds = analysis.load(runs['beam'])
    assert ds['q'].attrs['units'] == 'SI'
    units = dict(zip(ds['coordinate'].values, ds['q_unit'].values, strict=True))
    assert units['node2.r.x'] == 'm' and units['node2.rx.x'] == '1'
    assert ds['effort_unit'].sel(coordinate='node31.rz.z').item() == 'N m'
    assert ds['constraint_error'].dims == ('constraint_error_t', 'constraint_error_row')
    assert ds['constraint_error_rate'].shape == ds['constraint_error'].shape
