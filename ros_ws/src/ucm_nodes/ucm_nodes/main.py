"""The Jazzy-form ``main`` every ucm node shares: init, build, spin, one-line errors.

Exit codes: 0 after a normal stop (SIGINT/SIGTERM or shutdown), 2 for a bad parameter (one
line ``<node>: <reason>`` on stderr, no traceback), 1 for a failure while running (one line,
e.g. a refused message: ``<plant>: ControlError: /<plant>/control (stamp 0 ns): `effort` of
m9 is nan``). Once built, a node prints `READY_LINE` on stdout: the launcher names the nodes
that never got there, and stops those with SIGTERM rather than SIGINT (no traceback).

A built node stops through its `ucm_nodes.halt.Halt`: SIGINT/SIGTERM are its handler's (not
rclpy's, whose KeyboardInterrupt inside a callback the executor logs with a stack), and a
callback that raised ends the spin with its error, printed here in one line.
"""

from __future__ import annotations

from collections.abc import Callable
import os
import signal
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from ucm_nodes.dds import use_ucm_dds_profile
from ucm_nodes.executors import make_executor, spin_slice
from ucm_nodes.halt import Halt, HaltingNode

EXIT_OK = 0
EXIT_RUNTIME = 1
EXIT_BAD_PARAMETER = 2
#: printed (stdout) once the node is built; `ucm_bringup.launch` waits for it
READY_LINE = 'ucm_node ready'


def spin_until_halted(executor, halt: Halt) -> None:
    """Spin until `halt` (a signal, a failed callback) or shutdown, in slices
    (`ucm_nodes.executors.spin_slice`: never ``spin()``, which delivers nothing from another
    process in this rclpy; docs/ros_graph.md, "Executor")."""
    while rclpy.ok() and not halt.halted:
        spin_slice(executor, 0.5, halt.future)


def _profiler():
    """A running cProfile profiler if ``UCM_PROFILE_DIR`` is set (its spin loop, written to
    ``<dir>/<label>.prof`` at the end; for docs/ros_graph.md "Cost per tick"), else None."""
    if not os.environ.get('UCM_PROFILE_DIR'):
        return None
    import cProfile

    profile = cProfile.Profile(time.thread_time)  # CPU time of this thread, not wall
    profile.enable()
    return profile


def run_node(
    label: str,
    factory: Callable[[], HaltingNode],
    args: list[str] | None = None,
    *,
    spin: Callable | None = None,
    interrupt_code: int = EXIT_OK,
) -> int:
    """Initialise rclpy, build the node with `factory`, spin it until it halts.

    ``spin(node, executor) -> int`` replaces the default loop (`spin_until_halted`) and gives
    the exit code (the sim clock's ends the run); it returns once ``node.halt`` is halted
    too. ``interrupt_code`` is returned on SIGINT/SIGTERM.
    """
    use_ucm_dds_profile()  # before the participant exists (ucm_nodes.dds: why)
    # While building, Python's own SIGINT (KeyboardInterrupt, below) and SIGTERM (the end,
    # silent) stop the node; once built, its `Halt`.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = factory()
    except ValueError as exc:
        print(f'{label}: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return EXIT_BAD_PARAMETER
    except (KeyboardInterrupt, ExternalShutdownException):
        rclpy.try_shutdown()
        return interrupt_code
    except Exception as exc:  # stopped while building (rclpy shut down), or a real failure
        stopped = not rclpy.ok()
        rclpy.try_shutdown()
        if stopped:
            return interrupt_code
        print(f'{label}: {type(exc).__name__}: {" ".join(str(exc).split())}', file=sys.stderr)
        return EXIT_RUNTIME
    halt = node.halt
    signal.signal(signal.SIGINT, halt.on_signal)
    signal.signal(signal.SIGTERM, halt.on_signal)
    print(READY_LINE, flush=True)
    executor = make_executor()
    executor.add_node(node)
    code = EXIT_OK
    profile = _profiler()
    try:
        if spin is None:
            spin_until_halted(executor, halt)
        else:
            code = spin(node, executor)
        if halt.error is not None:
            raise halt.error
        if halt.signal is not None:
            code = interrupt_code
    except (KeyboardInterrupt, ExternalShutdownException):
        code = interrupt_code
    except Exception as exc:  # one line, never a traceback (DESIGN.md "Errors")
        print(f'{label}: {type(exc).__name__}: {" ".join(str(exc).split())}', file=sys.stderr)
        code = EXIT_RUNTIME
    finally:
        if profile is not None:
            profile.disable()
            profile.dump_stats(os.path.join(os.environ['UCM_PROFILE_DIR'], f'{label}.prof'))
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return code
