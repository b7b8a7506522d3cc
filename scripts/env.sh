# Sourced by every scripts/* entry: the environment every ucm process runs in.
# Loopback-only discovery for every process (see shared notes on ROS from pip).
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
UCM_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export UCM_ROOT
export AMENT_PREFIX_PATH="$UCM_ROOT/.venv"
# bytecode of our sources cached under .venv (not in the tree): ~0.25 s less per process
export PYTHONPYCACHEPREFIX="$UCM_ROOT/.venv/pycache"
unset PYTHONDONTWRITEBYTECODE
# Small dense linear algebra (UK solves, 100x101) is 10x slower with threaded BLAS on 2 cores.
export OPENBLAS_NUM_THREADS=1
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$UCM_ROOT/.venv/numba_cache}"
"$UCM_ROOT/scripts/setup"
UCM_PY="$UCM_ROOT/.venv/bin/python"
