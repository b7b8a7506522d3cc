"""`ucm_dynamics.jit_notice`: the "compiling ... (first run only)" line is printed when numba
will compile (an empty cache), and not when it loads the kernels from its cache."""

import os
from pathlib import Path
import subprocess
import sys

KERNEL = """
from numba import njit

@njit(cache=True)
def add_one(x):
    return x + 1.0
"""

MAIN = """
import sys
sys.path.insert(0, sys.argv[1])
from kern import add_one
from ucm_dynamics.jit_notice import CompileNotice, is_cached
notice = CompileNotice('test kernels', 1, add_one)
print('cached' if is_cached(add_one) else 'not cached')
notice()
add_one(1.0)
assert is_cached(add_one) is True  # compiled in this process now
assert notice() is False  # once per process
"""


def _run(tmp: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp / 'cache'))
    return subprocess.run([sys.executable, '-c', MAIN, str(tmp / 'src')], capture_output=True,
                          text=True, env=env, timeout=120, check=True)  # fmt: skip


def test_the_notice_shows_on_a_cold_cache_only(tmp_path):
    (tmp_path / 'src').mkdir()
    (tmp_path / 'src' / 'kern.py').write_text(KERNEL)
    cold = _run(tmp_path)
    assert cold.stdout.strip() == 'not cached'
    assert cold.stderr.strip() == '[ucm] compiling the test kernels (first run only, ~1 s)'
    warm = _run(tmp_path)
    assert warm.stdout.strip() == 'cached' and warm.stderr == ''
    # an edited source file makes the cache stale: numba recompiles, and the notice says so
    (tmp_path / 'src' / 'kern.py').write_text(KERNEL + '\n# edited\n')
    assert 'compiling the test kernels' in _run(tmp_path).stderr
