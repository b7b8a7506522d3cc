"""End-to-end: the CLI as a user runs it, recordings read back by independent readers."""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from ucm_dynamics import scenarios
from ucm_dynamics.simulate import simulate_scenario

REPO = Path(__file__).resolve().parents[2]
FAST = ['--set', 'run.record_period=0.05']


def ucm(*args, check=True, timeout=300):
    env = dict(os.environ, OPENBLAS_NUM_THREADS='1')
    proc = subprocess.run(
        [sys.executable, '-m', 'ucm_bringup.cli', *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=REPO,
    )
    if check and proc.returncode != 0:
        raise AssertionError(f'ucm {args} failed ({proc.returncode}): {proc.stderr}')
    return proc


def test_scripts_ucm_wrapper_lists_every_builtin():
    proc = subprocess.run(
        [str(REPO / 'scripts' / 'ucm'), 'list'],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    listed = [line.split()[0] for line in proc.stdout.splitlines()]
    assert listed == scenarios.builtin_names()


def test_show_prints_yaml_that_loads_back_identically(tmp_path):
    text = ucm('show', 'ex4_random_state', '--set', 'control.h_star=240').stdout
    path = tmp_path / 'edited.yaml'
    path.write_text(text)
    again = scenarios.load(str(path))
    ref = scenarios.load('ex4_random_state', {'control.h_star': 240.0})
    assert again.data == ref.data
    assert np.array_equal(again.q0, ref.q0)
    assert yaml.safe_load(text)['lattice']['random']['seed'] == 12345


def test_embedded_recording_equals_the_simulation_in_two_readers(tmp_path):
    out = tmp_path / 'ex5.mcap'
    ucm('run', 'ex5_fpu', '--mode', 'embedded', '--duration', '10', '--out', str(out), *FAST)
    sc = scenarios.load('ex5_fpu', {'run.duration': 10.0, 'run.record_period': 0.05})
    expected = []
    simulate_scenario(
        sc, recorder=lambda t, q, v, u: expected.append((round(t * 1e9), q.copy(), u.copy()))
    )

    from rosbags.highlevel import AnyReader

    with AnyReader([out]) as reader:
        conns = [c for c in reader.connections if c.topic == '/lattice/state']
        got = [
            (ts, reader.deserialize(raw, c.msgtype))
            for c, ts, raw in reader.messages(connections=conns)
        ]
        topics = {c.topic for c in reader.connections}
    assert topics == {
        '/clock',
        '/lattice/state',
        '/lattice/markers',
        '/lattice/control',
        '/lattice/wrench',
        '/lattice/energy',
        '/tf',  # the wrenches' frames in world, at every instant
    }
    assert len(got) == len(expected) == 201
    for (ts, msg), (ns, q, u) in zip(got, expected, strict=True):
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert stamp == ns == ts
        assert np.array_equal(msg.position, q)
        assert np.array_equal(msg.effort, u)

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(out, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        controls = [
            m.effort for _, _, _, m in reader.iter_decoded_messages(topics=['/lattice/control'])
        ]
    assert len(controls) == 201
    assert np.array_equal(np.array(controls), np.array([u[[74, 75]] for _, _, u in expected]))


def _assert_units_in_keys(summary: dict) -> None:
    """Every `ucm analyze --json` number names its unit (or is a name, count or ratio)."""
    from ucm_bringup.analysis import UNITLESS_KEYS

    units = ('_s', '_J', '_m', '_rad', '_Nm', '_N', '_rad_s2', '_si')
    bare = [key for key in summary if key not in UNITLESS_KEYS and not key.endswith(units)]
    assert not bare, bare


def test_analyze_reports_the_thesis_numbers_and_writes_plots(tmp_path):
    out = tmp_path / 'ex1.mcap'
    run = ucm(
        'run',
        'ex1_homogeneous',
        '--mode',
        'embedded',
        '--duration',
        '26',
        '--out',
        str(out),
        *FAST,
    )
    assert 'control onset' in run.stdout and '36.2706' in run.stdout
    import json

    proc = ucm(
        'analyze',
        str(out),
        '--json',
        '--plots',
        str(tmp_path / 'plots'),
        '--csv',
        str(tmp_path / 'states.csv'),
    )
    summary = json.loads(proc.stdout)
    assert summary['H0_J'] == pytest.approx(36.27065, abs=1e-4)
    assert summary['control_onset_s'] == pytest.approx(8.56, abs=0.05)
    assert summary['t_reach_1pct_s'] == pytest.approx(9.22, abs=0.05)
    assert summary['H_end_J'] == pytest.approx(150.0, abs=1e-4)
    _assert_units_in_keys(summary)
    for name in ('energy.png', 'control.png', 'spacetime.png', 'markers.png'):
        assert (tmp_path / 'plots' / name).stat().st_size > 10_000
    header = (tmp_path / 'states.csv').read_text().splitlines()[0].split(',')
    assert header[:2] == ['t [s]', 'q_m1 [m]'] and len(header) == 1 + 3 * 101
    assert header[-1] == 'effort_m101 [N]'


@pytest.mark.parametrize(
    ('args', 'needle'),
    [
        (['run', 'ex1_homogeneous', '--set', 'lattice.masses=-1'], '`lattice.masses`'),
        (['run', 'ex1_homogeneous', '--set', 'control.actuators=[200]'], '`control.actuators`'),
        (['run', 'ex1_homogeneous', '--set', 'control.alpha0=0'], '`control.alpha0`'),
        (['run', 'ex1_homogeneous', '--set', 'initial.q={}'], '`initial.q`'),
        (['run', 'ex1_homogeneous', '--duration', '-3'], '`run.duration`'),
        (['run', 'ex1_homogeneous', '--set', 'typo=1'], '`typo`'),
        (['run', 'no_such_thing'], '`SCENARIO`'),
        (['run', 'ex1_homogeneous', '--mode', 'warp'], 'invalid choice'),
        (['run', 'appf_counterexample', '--set', 'control.insist=false'], 'sufficient'),
        (['analyze', '/nonexistent.mcap'], '`RUN.mcap`'),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, args, needle):
    out = tmp_path / 'never.mcap'
    proc = ucm(*args, *(['--out', str(out)] if args[0] == 'run' else []), check=False)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('ucm: error:') and needle in lines[0]
    assert 'Traceback' not in proc.stderr
    assert not out.exists() and not Path(str(out) + '.part').exists()


def test_ctrl_c_during_an_embedded_run_leaves_a_valid_recording(tmp_path):
    out = tmp_path / 'interrupted.mcap'
    env = dict(os.environ, OPENBLAS_NUM_THREADS='1')
    proc = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'ucm_bringup.cli',
            'run',
            'ex1_homogeneous',
            '--mode',
            'embedded',
            '--duration',
            '500',  # long enough to be interrupted (the default is 25 s)
            '--out',
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=REPO,
    )

    def part_size() -> int:  # the run writes <stem>.<run id>.mcap.part, renamed at the end
        return max((p.stat().st_size for p in tmp_path.glob('interrupted*.part')), default=0)

    # the event is the file's size (past the first chunks), whatever the host's speed or a
    # first run's compiling takes; the limit is only a safety net
    deadline = time.monotonic() + 600
    while part_size() < 200_000 and proc.poll() is None:
        assert time.monotonic() < deadline, 'no 200 kB recorded within 600 s'
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()[1][-2000:]
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode != 0
    assert out.exists() and not list(tmp_path.glob('*.part'))
    from ucm_bringup import analysis

    rec = analysis.load_recording(out)
    assert 0 < rec.t[-1] < 500
    assert np.all(np.diff(rec.t) > 0)
    assert 'Traceback' not in err


def test_beam_embedded_run_reproduces_locking_and_exports_the_tip(tmp_path):
    out = tmp_path / 'beam.mcap'
    ucm('run', 'beam_5_locking', '--mode', 'embedded', '--duration', '0.13', '--out', str(out))
    import json

    csv_path = tmp_path / 'tip.csv'
    summary = json.loads(ucm('analyze', str(out), '--json', '--csv', str(csv_path)).stdout)
    # beam spec §15: 5 elements, full integration lock at about -0.039 m, t = 0.113 s
    assert summary['tip_lowest_z_m'] == pytest.approx(-0.0391, abs=5e-4)
    assert summary['tip_lowest_time_s'] == pytest.approx(0.113, abs=0.002)
    assert summary['tip_max_abs_y_m'] < 1e-12
    assert summary['energy_drift_relative'] < 1e-7
    _assert_units_in_keys(summary)
    table = np.loadtxt(tmp_path / 'tip_tip.csv', delimiter=',', skiprows=1)
    assert table.shape == (131, 7)
    assert table[0, 1] == pytest.approx(0.35) and np.min(table[:, 3]) == summary['tip_lowest_z_m']


SMALL = [
    '--set',
    'lattice.n=11',
    '--set',
    'initial.q={6: 2.0}',
    '--set',
    'control.actuators=[8, 9]',
    '--set',
    'control.h_star=40',
    '--set',
    'run.record_period=0.01',
]


def test_lockstep_cli_run_decimates_and_equals_the_embedded_sampled_run(tmp_path):
    """`ucm run --mode lockstep --control-period P` (processes, ROS) recording at the scenario's
    record period equals `--mode embedded --control-period P` bit for bit at those instants."""
    ros_out, emb_out = tmp_path / 'ros.mcap', tmp_path / 'emb.mcap'
    common = ['--duration', '1.5', '--control-period', '0.002', *SMALL]
    ucm('run', 'ex1_homogeneous', '--mode', 'lockstep', '--out', str(ros_out), *common)
    ucm('run', 'ex1_homogeneous', '--mode', 'embedded', '--out', str(emb_out), *common)
    from ucm_bringup import analysis
    from ucm_bringup.mcap_reader import read_channels

    ros, emb = analysis.load_recording(ros_out), analysis.load_recording(emb_out)
    assert np.array_equal(ros.t, emb.t) and ros.t.size == 151
    assert np.array_equal(ros.q, emb.q) and np.array_equal(ros.v, emb.v)
    assert np.array_equal(ros.control, emb.control)
    assert abs(ros.energy['total'][-1] - ros.energy['total'][0]) > 1.0  # the control acted
    assert read_channels(ros_out)['/lattice/wrench'].count == 2 * 151  # m8 and m9 every kept tick
    # their frames: one /tf per kept state, where the embedded run puts them (run ids differ)
    from ucm_bringup.mcap_reader import read_run

    def frames(path) -> list:
        return [
            [(x.child_frame_id.rpartition('/')[2], x.header.stamp.sec, x.header.stamp.nanosec,
              x.transform.translation.x) for x in msg.transforms]
            for _, msg in read_run(path, ['/tf']).topics['/tf']
        ]  # fmt: skip

    ros_frames = frames(ros_out)
    assert len(ros_frames) == 151 and ros_frames == frames(emb_out)
    assert ros.metadata['ucm_run']['scenario'] == 'ex1_homogeneous'
    assert 'ucm_decimation' in ros.metadata or any('decimat' in k for k in ros.metadata)


def test_beam_lockstep_run_is_its_own_plant_node_and_equals_embedded(tmp_path):
    """The beam as a ROS plant node (free fall, no controller): `ucm run beam_8_verlet
    --mode lockstep --control-period 1e-4` records /beam/state and /beam/energy equal to
    the embedded sample-and-hold run bit for bit."""
    ros_out, emb_out = tmp_path / 'ros.mcap', tmp_path / 'emb.mcap'
    common = ['--control-period', '0.0001', '--duration', '0.02']
    ucm('run', 'beam_8_verlet', '--mode', 'lockstep', '--out', str(ros_out), *common)
    ucm('run', 'beam_8_verlet', '--mode', 'embedded', '--out', str(emb_out), *common)
    from ucm_bringup import analysis
    from ucm_bringup.mcap_reader import read_channels

    ros, emb = analysis.load_recording(ros_out), analysis.load_recording(emb_out)
    assert ros.t.size == 21 and np.array_equal(ros.t, emb.t)
    assert np.array_equal(ros.q, emb.q) and np.array_equal(ros.v, emb.v)
    assert ros.energy.keys() == emb.energy.keys() == {'kinetic', 'elastic', 'gravitational',
                                                       'total'}  # fmt: skip
    for label in ros.energy:
        assert np.array_equal(ros.energy[label], emb.energy[label])
    assert ros.q[-1, ros.names.index('node9.r.z')] < -1e-3  # it fell
    channels = read_channels(ros_out)
    assert {'/beam/state', '/beam/energy', '/beam/markers', '/beam/parameter_changes',
            '/clock'} == set(channels)  # fmt: skip
    assert channels['/beam/markers'].type_name == 'visualization_msgs/msg/MarkerArray'


def test_analyze_animates_and_draws_the_beam_shapes(tmp_path):
    out = tmp_path / 'beam.mcap'
    ucm('run', 'beam_5_locking', '--mode', 'embedded', '--duration', '0.05', '--out', str(out))
    gif, plots = tmp_path / 'beam.gif', tmp_path / 'plots'
    ucm('analyze', str(out), '--plots', str(plots), '--animate', str(gif))
    from PIL import Image

    with Image.open(gif) as image:
        assert image.n_frames >= 20 and image.size[0] > 300
    assert {p.name for p in plots.iterdir()} >= {'energy.png', 'tip.png', 'shapes.png'}
    bad = ucm('analyze', str(out), '--animate', str(tmp_path / 'x.png'), check=False)
    assert bad.returncode == 2 and bad.stderr.count('\n') == 1 and '.gif' in bad.stderr


def test_gyro_lockstep_equals_embedded_sampled_and_synchronises(tmp_path):
    """Gyros over ROS: plant `gyros`, controller `sync`; lockstep == embedded
    --control-period P bit for bit, /sync/constraint_error recorded, errors decaying."""
    ros_out, emb_out = tmp_path / 'ros.mcap', tmp_path / 'emb.mcap'
    common = ['--duration', '3', '--control-period', '0.01', '--set', 'run.record_period=0.05']
    ucm('run', 'gyro_ex1_sine_chain', '--mode', 'lockstep', '--out', str(ros_out), *common)
    ucm('run', 'gyro_ex1_sine_chain', '--mode', 'embedded', '--out', str(emb_out), *common)
    from ucm_bringup import analysis
    from ucm_bringup.mcap_reader import read_channels

    ros, emb = analysis.load_recording(ros_out), analysis.load_recording(emb_out)
    assert ros.names == ['master', 'slave1', 'slave2', 'slave3', 'slave4']
    assert ros.t.size == 61 and np.array_equal(ros.t, emb.t)
    assert np.array_equal(ros.q, emb.q) and np.array_equal(ros.v, emb.v)
    assert np.array_equal(ros.effort, emb.effort) and np.array_equal(ros.control, emb.control)
    error = ros.diagnostics['constraint_error']
    assert error.names == ['slave1', 'slave2', 'slave3', 'slave4']
    assert np.array_equal(error.position, ros.q[:, :1] - ros.q[:, 1:])
    # sample-and-hold at 0.01 s keeps e'' + e' + 2e = 0 to first order: decaying as e^(-t/2)
    assert np.max(np.abs(error.position[-1])) < 0.5 * np.max(np.abs(error.position[0]))
    channels = read_channels(ros_out)
    assert channels['/gyros/wrench'].count == 4 * 61
    assert {'/gyros/state', '/gyros/control', '/sync/constraint_error'} <= set(channels)


def test_beam_tracking_lockstep_equals_embedded_sampled(tmp_path):
    """Beam control over ROS: controller `beam_tracking`, lockstep == embedded
    --control-period P bit for bit; the errors of the stabilised circle (Ex. 3) shrink."""
    ros_out, emb_out = tmp_path / 'ros.mcap', tmp_path / 'emb.mcap'
    common = ['--duration', '0.002', '--control-period', '1e-5', '--set',
              'run.record_period=1e-4']  # fmt: skip
    name = 'beam_ctrl_ex3_circle_stabilised'
    ucm('run', name, '--mode', 'lockstep', '--out', str(ros_out), *common)
    ucm('run', name, '--mode', 'embedded', '--out', str(emb_out), *common)
    from ucm_bringup import analysis
    from ucm_bringup.mcap_reader import read_channels

    ros, emb = analysis.load_recording(ros_out), analysis.load_recording(emb_out)
    assert ros.t.size == 21 and np.array_equal(ros.q, emb.q) and np.array_equal(ros.v, emb.v)
    assert np.array_equal(ros.control, emb.control)
    error = ros.diagnostics['constraint_error']
    assert error.names == ['node31.r.x', 'node31.r.y', 'node31.r.z']
    assert np.array_equal(error.position, emb.diagnostics['constraint_error'].position)
    # phi_z(0) = -R: the stabilisation (s + 80)^2 pulls it in (first-order hold adds lag)
    assert error.position[0, 2] == pytest.approx(-0.05)
    assert abs(error.position[-1, 2]) < 0.05
    assert read_channels(ros_out)['/beam/wrench'].count == 21  # node31 every kept tick
