"""``ucm lyapunov``: the plant's registry names the systems, the compiled variational system
is used, and Liouville's identity (Σλ = <tr J>) holds for each (spec §3.7)."""

import json

from test_cli import ucm


def test_lyapunov_json_satisfies_liouville_for_master_and_slaves():
    proc = ucm('lyapunov', 'gyro_ex1_sine_chain', '--duration', '5', '--json')
    spectra = json.loads(proc.stdout)['spectra']
    assert [s['system'] for s in spectra] == ['master', 'slaves (uncontrolled)']
    assert [len(s['exponents']) for s in spectra] == [2, 8]
    for s in spectra:
        # the QR-free check: the exponents' sum is the mean divergence of the flow
        assert abs(s['sum'] - s['divergence_mean']) < 1e-8
        assert abs(s['tau_exponent']) < 1e-12


def test_lyapunov_of_a_plant_without_a_jacobian_is_one_line_exit_2():
    proc = ucm('lyapunov', 'ex1_homogeneous', '--duration', '5', check=False)
    assert proc.returncode == 2
    assert proc.stderr.count('\n') == 1 and '`SCENARIO`' in proc.stderr
