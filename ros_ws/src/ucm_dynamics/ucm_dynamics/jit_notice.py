"""Say so, once, when numba is about to compile kernels instead of loading them.

A first run compiles the numba kernels for tens of seconds (``cache=True`` keeps them for
later runs, in ``NUMBA_CACHE_DIR``); without a word that looks like a hang. A
`CompileNotice` is called right before the first dispatch of its kernels: if one of them is
neither compiled in this process nor has an up-to-date entry in numba's on-disk cache (its
index file, which numba empties when the source file's stamp changed), it prints one line
``[ucm] compiling the beam kernels (first run only, ~20 s)`` on stderr. Nothing is printed
when the kernels load from the cache, or when the cache cannot be inspected.
"""

from __future__ import annotations

import sys


def is_cached(dispatcher) -> bool | None:
    """Whether numba will load `dispatcher` rather than compile it.

    True: compiled in this process, or its cache index holds entries for the current source
    stamp; False: no usable index (numba will compile); None: cannot tell (not a caching
    dispatcher, or numba's cache internals changed).
    """
    if getattr(dispatcher, 'overloads', None):
        return True
    cache_file = getattr(getattr(dispatcher, '_cache', None), '_cache_file', None)
    if cache_file is None:
        return None
    try:
        return bool(cache_file._load_index())
    except Exception:  # a private numba API: any change of it means "cannot tell"
        return None


class CompileNotice:
    """One line on stderr before the first dispatch of `dispatchers` when numba will compile.

    Parameters
    ----------
    what : str
        What is compiled (``'beam kernels'``).
    seconds : float
        The compile time to announce [s of CPU, measured on the 2-core machine].
    *dispatchers
        The entry points (numba dispatchers with ``cache=True``) called first.
    """

    def __init__(self, what: str, seconds: float, *dispatchers) -> None:
        self.what = what
        self.seconds = seconds
        self.dispatchers = dispatchers
        self.pending = True  # callers test this attribute: one check per process

    def __call__(self, stream=None) -> bool:
        """Check once (later calls return False at once); True if the line was printed."""
        if not self.pending:
            return False
        self.pending = False
        if not any(is_cached(d) is False for d in self.dispatchers):
            return False
        print(
            f'[ucm] compiling the {self.what} (first run only, ~{self.seconds:g} s)',
            file=sys.stderr if stream is None else stream,
            flush=True,
        )
        return True
