"""End a ucm process whose work is done without the interpreter's finalisation.

At exit CPython tears down every module and object. With numba and llvmlite loaded (every
compiled plant, the CLI of a compiled run) that took 0.3-1.3 s of wall time on the 2-core
machine after the run was complete: 0.03 s with ``os._exit`` (a 2 ms compiled run through
the CLI, measured from its last line to the shell). Nothing is lost by skipping it once the
work is done: files are closed by their context managers, and the atexit handlers (an
unclosed ``RunWriter`` finalises its file there, logging flushes) still run, here, before
the process ends. A node calls it after ``rclpy.try_shutdown()``, so its DDS participant is
gone by then.

Only a normal return or ``SystemExit`` ends fast; any other exception propagates as usual.
"""

from __future__ import annotations

import atexit
from collections.abc import Callable
import contextlib
import os
import sys
from typing import NoReturn


def exit_code(code: object) -> int:
    """The process exit status of a ``sys.exit(code)`` argument, as CPython maps it: None is
    0, an int is itself, anything else is printed to stderr and gives 1."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=sys.stderr)
    return 1


def exit_now(code: object = 0) -> NoReturn:
    """Run the atexit handlers, flush stdout and stderr, and end the process with `code`."""
    status = exit_code(code)
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # a closed or broken pipe
            stream.flush()
    os._exit(status)


def run_main(main: Callable[[], object]) -> NoReturn:
    """``sys.exit(main())`` without the interpreter's finalisation (module docstring)."""
    try:
        code = main()
    except SystemExit as exc:
        code = exc.code
    exit_now(code)
