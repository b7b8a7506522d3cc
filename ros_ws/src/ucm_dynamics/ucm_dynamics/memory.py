"""The memory a run may take, and the one-line refusal of one that would take more.

The budget is the system's available memory (``MemAvailable`` of ``/proc/meminfo``) or,
when the environment sets ``UCM_MEMORY_LIMIT`` (bytes, or with a suffix ``K``, ``M``, ``G``:
``2G``), the smaller of the two: on a machine shared by several users a run can be kept to
its share. Estimates are made from the model's sizes before anything is allocated.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

_SUFFIXES = {'': 1, 'K': 2**10, 'M': 2**20, 'G': 2**30, 'T': 2**40}


def size_text(n: float) -> str:
    """Bytes as a short decimal size (MB, GB or TB)."""
    for unit, scale in (('TB', 1e12), ('GB', 1e9)):
        if n >= scale:
            return f'{n / scale:.3g} {unit}'
    return f'{n / 1e6:.3g} MB'


def _limit() -> int | None:
    """``UCM_MEMORY_LIMIT`` in bytes (None: unset); ValueError naming it when malformed."""
    text = os.environ.get('UCM_MEMORY_LIMIT', '').strip()
    if not text:
        return None
    number, suffix = (text[:-1], text[-1].upper()) if text[-1].isalpha() else (text, '')
    try:
        value = float(number) * _SUFFIXES[suffix]
    except (KeyError, ValueError):
        value = -1.0
    if not value > 0 or value == float('inf'):
        raise ValueError(
            f'`UCM_MEMORY_LIMIT` must be a positive size in bytes (suffix K, M, G or T '
            f'allowed, e.g. 2G); got {text!r}'
        )
    return int(value)


def available_bytes() -> int | None:
    """The memory a run may take [bytes]: ``MemAvailable``, capped by ``UCM_MEMORY_LIMIT``
    (None when neither is known)."""
    limit = _limit()
    with contextlib.suppress(OSError, ValueError, IndexError):
        for line in Path('/proc/meminfo').read_text().splitlines():
            if line.startswith('MemAvailable:'):
                free = int(line.split()[1]) * 1024
                return free if limit is None else min(free, limit)
    return limit


def budget_text() -> str:
    """What `available_bytes` is, for messages (``21 GB available``)."""
    avail = available_bytes()
    capped = os.environ.get('UCM_MEMORY_LIMIT', '').strip()
    where = ' (UCM_MEMORY_LIMIT)' if capped and avail == _limit() else ''
    return f'{size_text(avail or 0)} available{where}'
