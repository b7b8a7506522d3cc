"""`ucm_dynamics.jit_cache.drop_stale`: a cached kernel that compiles in a function of
another file follows that file's edits (numba's own cache would load the old code)."""

import os
from pathlib import Path
import subprocess
import sys
import textwrap

import pytest

KERNEL = textwrap.dedent(
    """
    import numba
    import dep
    from ucm_dynamics import jit_cache

    @numba.njit(cache=True)
    def kernel(x):
        return dep.scale(x)

    if USE_DROP_STALE:
        jit_cache.drop_stale([kernel], [__file__, dep.__file__])
    """
)


def _run(tmp_path: Path, factor: int, drop_stale: bool) -> float:
    dep = tmp_path / 'dep.py'
    dep.write_text(
        f'import numba\n\n@numba.njit(cache=True)\ndef scale(x):\n    return {factor} * x\n'
    )
    # numba knows a source by its size and mtime: two edits within one tick of the file
    # system's clock (a fast host) would look the same, so each edit gets its own mtime
    stamp = (1_700_000_000 + factor) * 10**9
    os.utime(dep, ns=(stamp, stamp))
    kernel = tmp_path / 'kern.py'
    if not kernel.exists():  # written once: only the dependency changes
        kernel.write_text(KERNEL.replace('USE_DROP_STALE', str(drop_stale)))
    env = {**os.environ, 'NUMBA_CACHE_DIR': str(tmp_path / 'cache'), 'PYTHONPATH': os.pathsep.join(
        [str(tmp_path), *sys.path])}  # fmt: skip
    out = subprocess.run(
        [sys.executable, '-c', 'import kern; print(kern.kernel(1.0))'],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    return float(out.stdout.strip())


@pytest.mark.parametrize('drop_stale', [False, True])
def test_an_edited_dependency_recompiles_the_kernel(tmp_path, drop_stale):
    assert _run(tmp_path, 2, drop_stale) == 2.0
    stale = _run(tmp_path, 3, drop_stale)
    # numba alone keeps the machine code of the old `scale` (why jit_cache exists)
    assert stale == (3.0 if drop_stale else 2.0)
