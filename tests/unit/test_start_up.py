"""Start-up of a run: what an embedded run imports (each import is CPU that every run pays).

The compiled DOP853 takes scipy's tableau from its file, not through ``scipy.integrate``
(whose import pulls scipy.special, optimize and sparse: about 1.5 s of CPU on the 2-core
machine, a third of the start-up of an embedded lattice run).
"""

import subprocess
import sys

import numpy as np
import pytest


def _python(code: str) -> str:
    """stdout of `code` run by a fresh interpreter (this one's imports do not count)."""
    out = subprocess.run(
        [sys.executable, '-c', code], capture_output=True, text=True, timeout=300, check=True
    )
    return out.stdout + out.stderr


def test_dop853_tableau_is_scipys():
    from scipy.integrate._ivp import dop853_coefficients as scipy_tableau

    from ucm_dynamics import compiled_dop853

    theirs = [getattr(scipy_tableau, name) for name in ('A', 'B', 'C', 'E3', 'E5', 'D')]
    for ours, scipys in zip(compiled_dop853.TABLEAU, theirs, strict=True):
        assert np.array_equal(ours, scipys)
    assert compiled_dop853.N_STAGES == scipy_tableau.N_STAGES
    assert compiled_dop853.N_STAGES_EXTENDED == scipy_tableau.N_STAGES_EXTENDED
    assert compiled_dop853.INTERPOLATOR_POWER == scipy_tableau.INTERPOLATOR_POWER


def test_an_embedded_lattice_run_imports_neither_scipy_integrate_nor_rclpy(tmp_path):
    """A whole (short) embedded run in a fresh interpreter: the CLI, the compiled lattice,
    the recording (its QoS from `ucm_msgs_py.qos.offered_policy`) and the summary; at the
    end neither scipy.integrate nor rclpy (~0.1 s) is in sys.modules."""
    code = (
        'import sys\n'
        'from ucm_bringup import cli\n'
        f"sys.argv = ['ucm', 'run', 'ex1_homogeneous', '--mode', 'embedded', '--duration', '2',"
        f" '--out', {str(tmp_path / 'run.mcap')!r}]\n"
        'try:\n'
        '    cli.main()\n'
        'except SystemExit as exc:\n'
        '    assert not exc.code, exc.code\n'
        "print('loaded:', sorted(m for m in sys.modules\n"
        "                        if m.startswith(('scipy.integrate', 'rclpy'))))\n"
    )
    out = _python(code)
    assert (tmp_path / 'run.mcap').is_file()
    assert 'loaded: []' in out, out[-2000:]


def test_integrators_and_a_lattice_scenario_do_not_import_numba():
    """The compiled band kernels of the implicit integrator load with it
    (`ucm_dynamics.band_kernels`): a process that only loads a scenario (a controller node,
    ``ucm show``) does not pay numba's import."""
    code = (
        'import sys\n'
        'from ucm_dynamics import integrators, scenarios\n'
        "scenarios.load('ex1_homogeneous')\n"
        "print('numba loaded:', 'numba' in sys.modules)\n"
    )
    out = _python(code)
    assert 'numba loaded: False' in out, out


@pytest.mark.parametrize(('method', 'loads'), [('DOP853', False), ('RK45', True)])
def test_a_plant_node_imports_scipy_integrate_only_for_the_generic_interval(method, loads):
    """The lattice plant with DOP853 integrates its compiled interval: building it (the
    critical path of a run's start-up) does not import scipy.integrate, ~0.5 s of CPU after
    numba. RK45 has no compiled interval: it is imported while building, before the first
    tick's watchdog."""
    code = (
        'import os, sys\n'
        'import rclpy\n'
        'from rclpy.parameter import Parameter\n'
        'from ucm_dynamics import scenarios\n'
        'from ucm_plants.plant_node import PlantNode\n'
        f"sc = scenarios.load('ex1_homogeneous', ['integrator.method={method}'])\n"
        'params = [Parameter(k, value=v) for k, v in sc.to_ros_params().items()]\n'
        "rclpy.init(domain_id=int(os.environ['ROS_DOMAIN_ID']))\n"
        "node = PlantNode('lattice', parameter_overrides=params)\n"
        "print('scipy.integrate loaded:', 'scipy.integrate' in sys.modules)\n"
        'node.destroy_node()\n'
        'rclpy.shutdown()\n'
    )
    out = _python(code)
    assert f'scipy.integrate loaded: {loads}' in out, out[-2000:]
