"""Drop numba's cached kernels of a module when a file they compile in has changed.

numba's on-disk cache (``cache=True``) checks only the stamp of the file that defines the
cached function. A kernel that calls compiled functions of other modules (the beam's
generalized-alpha loop calls `generalized_alpha` and `elastic_numba`) would otherwise keep
loading its old machine code after those files were edited: a silently wrong kernel.
`drop_stale` keys the module's cache entries on a digest of every source file they
compile in; when the digest changed, it deletes the module's index and data files, so
numba compiles afresh (and `jit_notice` says so).
"""

from __future__ import annotations

from collections.abc import Sequence
import contextlib
import hashlib
import os
from pathlib import Path


def sources_digest(sources: Sequence[str | os.PathLike]) -> str:
    """sha256 of the contents of `sources` (their names where unreadable), 16 hex digits."""
    hasher = hashlib.sha256()
    for path in sources:
        try:
            hasher.update(Path(path).read_bytes())
        except OSError:
            hasher.update(str(path).encode())
    return hasher.hexdigest()[:16]


def drop_stale(dispatchers: Sequence, sources: Sequence[str | os.PathLike]) -> bool:
    """Delete the cache entries of `dispatchers` unless they were made from `sources` as
    they are now; True if entries were dropped. Call before their first dispatch.

    The digest of the sources is kept next to the entries (``<module>.sources``). Anything
    that cannot be inspected or written is left as numba has it.
    """
    caches = [getattr(d, '_cache', None) for d in dispatchers]
    paths = {Path(c._cache_path) for c in caches if getattr(c, '_cache_path', None)}
    if len(paths) != 1:
        return False  # no caching dispatcher, or numba's internals changed
    cache_dir = paths.pop()
    module = Path(dispatchers[0].py_func.__code__.co_filename).stem
    marker = cache_dir / f'{module}.sources'
    digest = sources_digest(sources)
    with contextlib.suppress(OSError):
        if marker.read_text() == digest:
            return False
    dropped = False
    for entry in cache_dir.glob(f'{module}.*.nb[ic]'):
        with contextlib.suppress(OSError):
            entry.unlink()
            dropped = True
    with contextlib.suppress(OSError):
        cache_dir.mkdir(parents=True, exist_ok=True)
        part = marker.with_suffix(f'.{os.getpid()}.part')
        part.write_text(digest)
        part.replace(marker)
    return dropped
