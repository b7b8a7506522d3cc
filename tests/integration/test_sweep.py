"""``ucm sweep`` on a real dask.distributed cluster (in-process `LocalCluster`, worker
processes, 127.0.0.1): the table equals serial runs of the same points bit for bit; a
worker killed during a point loses no point and ``--resume`` runs only the missing ones; a
worker started in its own process (a second host) serves points; bad keys and values are
refused in one line before anything is written.

Every wait is on the cluster's state (the scheduler's tasks, the workers it knows), with a
deadline only against a hang.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from ucm_bringup import cli, sweep

distributed = pytest.importorskip('distributed')

#: a deadline against a hang only (the waits are on state)
HANG_S = 600.0
#: short continuous Ex. 1 runs: the points of the tests
GRID = ['control.alpha0=0.05,0.1', 'control.h_star=120,150']


def _plan(grid=GRID, duration=2.0) -> sweep.Plan:
    return sweep.make_plan('ex1_homogeneous', grid, duration=duration)


def _wait_for(condition, what: str) -> None:
    deadline = time.monotonic() + HANG_S
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f'gave up waiting for {what}')
        time.sleep(0.05)


def _same_numbers(results, expected) -> None:
    """Every column but where and when a point ran, equal bit for bit (NaN included)."""
    names = [n for n in expected.column_names if n not in sweep.PLACE_COLUMNS]
    assert [n for n in results.column_names if n not in sweep.PLACE_COLUMNS] == names
    for name in names:
        got, want = results.column(name).to_pylist(), expected.column(name).to_pylist()
        if results.column(name).type == 'double':
            got, want = np.array(got).view(np.uint64), np.array(want).view(np.uint64)
            assert np.array_equal(got, want), name
        else:
            assert got == want, name


@pytest.fixture(scope='module')
def client():
    with sweep.cluster_client(workers=2) as client:
        client.wait_for_workers(2, timeout=HANG_S)
        yield client


@pytest.fixture(scope='module')
def serial():
    """The rows of `_plan()` run one after the other in this process."""
    return sweep.serial_rows(_plan())


def test_sweep_equals_serial_runs(client, serial, tmp_path):
    plan = _plan()
    sweep.start(plan, tmp_path, force=False)
    outcome = sweep.run_sweep(plan, tmp_path, client, log=None)
    assert outcome.ran == 4 and outcome.counts == {'ok': 4}
    import pyarrow.parquet as pq

    results = pq.read_table(tmp_path / sweep.RESULTS_PARQUET)
    _same_numbers(results, sweep.table(plan, serial))
    assert results.column('H_star_J').to_pylist() == [120.0, 150.0, 120.0, 150.0]
    workers = set(results.column('worker').to_pylist())
    assert workers <= set(client.scheduler_info()['workers'])
    import xarray as xr

    with xr.open_dataset(tmp_path / sweep.RESULTS_NC, engine='scipy') as ds:
        assert ds['H_end_J'].dims == ('control.alpha0', 'control.h_star')
        h_end = np.array(results.column('H_end_J').to_pylist()).reshape(2, 2)
        assert np.array_equal(ds['H_end_J'].values, h_end)


def test_killed_worker_loses_no_point_and_resume_runs_the_missing(client, tmp_path):
    # point 2 is a long run: the worker running it is killed while it runs
    plan = sweep.make_plan('ex1_homogeneous', ['run.duration=1,2,100'])
    sweep.start(plan, tmp_path, force=False)
    pids = client.run(os.getpid)
    killed = {}

    def kill_when_running():
        for address, keys in client.processing().items():
            if any(str(k).startswith('ucm-point-2-') for k in keys):
                os.kill(pids[address], signal.SIGKILL)
                killed['address'] = address
                return True
        return False

    import threading

    outcome = {}
    thread = threading.Thread(
        target=lambda: outcome.update(o=sweep.run_sweep(plan, tmp_path, client, log=None))
    )
    thread.start()
    try:
        _wait_for(kill_when_running, 'point 2 to start on a worker')
    finally:
        thread.join(HANG_S)
    assert not thread.is_alive()
    rows = sweep.read_rows(tmp_path)
    assert sorted(rows) == [0, 1, 2]
    # retried on another worker (the killed one's replacement has a new address) or lost
    assert rows[2]['status'] == 'lost' or rows[2]['worker'] != killed['address']
    if rows[2]['status'] == 'ok':
        assert outcome['o'].written is not None
    # resume: a lost point and a missing one run again, the others are left as they were;
    # a line cut short by a crash is skipped
    points = tmp_path / sweep.POINTS_FILE
    lines = points.read_text().splitlines(keepends=True)
    kept = next(line for line in lines if line.startswith('{"point": 1,'))
    points.write_text(kept)
    sweep.append_row(tmp_path, 2, sweep.lost_row(RuntimeError('worker killed')))
    with open(points, 'a') as file:
        file.write('{"point": 0, "status": "o')
    assert sweep.read_rows(tmp_path)[2]['status'] == 'lost'
    (tmp_path / sweep.RESULTS_PARQUET).unlink(missing_ok=True)
    assert sweep.pending(plan, tmp_path) == [0, 2]
    again = sweep.run_sweep(plan, tmp_path, client, log=None)
    assert again.ran == 2 and again.counts == {'ok': 2}
    assert points.read_text().startswith(kept)
    assert sorted(sweep.read_rows(tmp_path)) == [0, 1, 2]
    import pyarrow.parquet as pq

    _same_numbers(pq.read_table(tmp_path / sweep.RESULTS_PARQUET),
                  sweep.table(plan, sweep.serial_rows(plan)))  # fmt: skip


def test_a_worker_of_another_process_serves_the_points(serial, tmp_path):
    from distributed import Client

    with sweep.local_cluster(0) as cluster, Client(cluster) as client:
        address = cluster.scheduler_address
        assert address.startswith('tcp://127.0.0.1:')
        command = ['-m', 'distributed.cli.dask_worker', address, '--nthreads', '1']
        command += ['--no-nanny', '--host', '127.0.0.1', '--no-dashboard']
        worker = subprocess.Popen(
            [sys.executable, *command],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            client.wait_for_workers(1, timeout=HANG_S)
            (remote,) = client.scheduler_info()['workers']
            plan = _plan()
            sweep.start(plan, tmp_path, force=False)
            outcome = sweep.run_sweep(plan, tmp_path, client, log=None)
            assert outcome.counts == {'ok': 4}
            import pyarrow.parquet as pq

            results = pq.read_table(tmp_path / sweep.RESULTS_PARQUET)
            assert set(results.column('worker').to_pylist()) == {remote}
            _same_numbers(results, sweep.table(plan, serial))  # one worker, same table
        finally:
            worker.terminate()
            worker.wait(HANG_S)


@pytest.mark.parametrize(
    ('argv', 'message'),
    [
        (['--grid', 'control.alpah0=0.1,0.2'], '(did you mean control.alpha0?)'),
        (['--grid', 'control.alpha0=0.1,-1'], '`control.alpha0` must lie in'),
        (['--grid', 'control.alpha0=0.1,0.1'], 'given twice'),
        (['--grid', 'control.alpha0'], '`--grid` takes KEY=V1,V2,...'),
        (['--random', 'control.alpha0=0.2:0.1', '--samples', '3'], 'LO < HI'),
        (['--random', 'control.actuators=1:3', '--samples', '3'], 'a number field only'),
        (['--grid', 'run.duration=1,2', '--duration', '3'], 'both swept and set'),
    ],
)
def test_bad_keys_and_values_are_refused_in_one_line(argv, message, tmp_path, capsys):
    out = tmp_path / 'sweep'
    code = cli.main(['sweep', 'ex1_homogeneous', *argv, '--out', str(out)])
    err = capsys.readouterr().err
    assert code == cli.EXIT_BAD_INPUT
    assert err.count('\n') == 1 and err.startswith('ucm: error: ') and message in err, err
    assert not out.exists()


def test_an_existing_sweep_is_kept_without_force(tmp_path, capsys):
    plan = _plan()
    sweep.start(plan, tmp_path, force=False)
    grid = [arg for g in GRID for arg in ('--grid', g)]
    code = cli.main(['sweep', 'ex1_homogeneous', *grid, '--duration', '2', '--out', str(tmp_path)])
    assert code == cli.EXIT_BAD_INPUT
    assert '`--resume' in capsys.readouterr().err
    assert sorted(p.name for p in Path(tmp_path).iterdir()) == [sweep.PLAN_FILE]
