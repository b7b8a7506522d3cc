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
# kernels compiled ahead of time (scripts/setup; ucm_dynamics.ahead_of_time): no numba at run time.
# Set it empty (UCM_AOT_DIR= scripts/ucm ...) to run with numba's JIT instead. A numba target
# override (NUMBA_CPU_NAME=generic) has its own folder: the JIT compiles for it, and so does the build.
export UCM_AOT_DIR="${UCM_AOT_DIR-$UCM_ROOT/.venv/aot${NUMBA_CPU_NAME:+-$NUMBA_CPU_NAME}}"
"$UCM_ROOT/scripts/setup"
UCM_PY="$UCM_ROOT/.venv/bin/python"
# The venv is active in the shell that sources this file: `python -m ucm_plants.lattice ...`
# (the commands `ucm show --ros-params` prints, README "Each node also runs alone") is the
# venv's python, as in `source .venv/bin/activate`.
export VIRTUAL_ENV="$UCM_ROOT/.venv"
case ":$PATH:" in
  *":$VIRTUAL_ENV/bin:"*) ;;
  *) PATH="$VIRTUAL_ENV/bin:$PATH" ;;
esac
export PATH
# The ROS wheels' bootstrapper (a .pth file) re-executes every new interpreter once, to put the
# ROS libraries on LD_LIBRARY_PATH. Set that path here, as it would, and mark it done: every
# ucm process (the CLI, each node, each test's child) then starts once, not twice
# (`python -c pass`: 0.15 -> 0.05 s of CPU). A process started elsewhere still bootstraps.
for _ucm_libs in "$UCM_ROOT"/.venv/lib/python3*/site-packages/ros_*.libs "$UCM_ROOT/.venv/lib"; do
  case ":${LD_LIBRARY_PATH:-}:" in
    *":$_ucm_libs:"*) ;;
    *) [ -d "$_ucm_libs" ] && LD_LIBRARY_PATH="$_ucm_libs${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" ;;
  esac
done
unset _ucm_libs
export LD_LIBRARY_PATH
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
