"""`ucm_nodes.fast_exit`: a finished process ends without the interpreter's finalisation,
and still runs its atexit handlers, flushes its output and exits with main's status."""

import subprocess
import sys

import pytest


def _run(body: str) -> subprocess.CompletedProcess:
    code = 'import atexit, sys\nfrom ucm_nodes.fast_exit import run_main\n' + body
    return subprocess.run(
        [sys.executable, '-c', code], capture_output=True, text=True, timeout=60, check=False
    )


@pytest.mark.parametrize(
    ('main', 'status', 'stderr'),
    [('return 3', 3, ''), ('return None', 0, ''), ('sys.exit(4)', 4, ''),
     ("sys.exit('ucm: error: bad')", 1, 'ucm: error: bad\n')],
)  # fmt: skip
def test_the_status_is_mains_as_sys_exit_gives_it(main, status, stderr):
    done = _run(f'def main():\n    {main}\nrun_main(main)\n')
    assert done.returncode == status
    assert done.stderr == stderr


def test_atexit_handlers_run_and_buffered_output_is_flushed():
    # stdout is a pipe here, so the prints sit in Python's buffer until the flush
    body = (
        "atexit.register(lambda: print('handler ran'))\n"
        "def main():\n    print('x' * 100000)\n    return 0\n"
        'run_main(main)\n'
        "print('never reached')\n"
    )
    done = _run(body)
    assert done.returncode == 0
    assert done.stdout == 'x' * 100000 + '\nhandler ran\n'


def test_an_unclosed_recording_is_finalised_by_its_atexit_handler(tmp_path):
    """A RunWriter left open registers its close with atexit: the file is complete."""
    path = tmp_path / 'left_open.mcap'
    body = (
        'from ucm_bringup.mcap_writer import RunWriter\n'
        'def main():\n'
        f'    w = RunWriter({str(path)!r})\n'
        "    w.write_serialized('/clock', 'rosgraph_msgs/msg/Clock', bytes(12), 5)\n"
        '    return 0\n'
        'run_main(main)\n'
    )
    done = _run(body)
    assert done.returncode == 0, done.stderr
    from ucm_bringup.mcap_reader import iter_raw

    assert [(topic, log_ns) for topic, _, log_ns, _, _ in iter_raw(path)] == [('/clock', 5)]


def test_an_exception_other_than_system_exit_propagates():
    done = _run("def main():\n    raise RuntimeError('boom')\nrun_main(main)\n")
    assert done.returncode == 1
    assert 'RuntimeError: boom' in done.stderr
