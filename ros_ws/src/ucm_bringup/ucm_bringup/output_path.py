"""Where ucm writes its files, and the rules that keep a user's files safe.

Every command that writes (``run``, ``recover``, ``analyze``, ``show --ros-params``) checks
each of its targets with `check_target` before it writes anything: a target is a regular
file or absent (``os.replace`` would turn a FIFO or a device such as /dev/null into a
regular file), an existing one is replaced only with ``--force``, and never one of the
command's own inputs. A recording's name ends in ``.mcap``, so that ``--force`` can never
replace a scenario, a params file or a CSV by a recording.

A run holds its recording path for its whole length (`lease_output`, an flock that the
kernel releases if the holder dies): a second run onto the same path is refused before it
starts. The recording is made beside the target (`recording_path`) and renamed onto it at
the end; a run that replaces an existing file but does not end as asked leaves it as it
was and keeps its own recording beside it (`aside_path`, `final_path`).

``analyze`` writes into hidden staging directories beside its targets (`StagedOutputs`),
checks every file it made, and only then moves them into place.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
import contextlib
import fcntl
import hashlib
import itertools
import os
from pathlib import Path
import re
import stat
import tempfile
from typing import TextIO

#: a name that may become part of a default path: no separator, no leading dot
PLAIN_STEM = re.compile(r'[A-Za-z0-9][A-Za-z0-9._-]*')
#: the flocks of the outputs runs are writing (`lease_output`), one file per path
LOCK_DIR = Path(os.environ.get('TMPDIR', '/tmp')) / 'ucm_outputs'
#: lock files of the leases this process holds (a nested `lease_output` reuses its lease)
_HELD: set[Path] = set()

#: an input of a command: (what it is, its path): ('the file recovered', Path('x.part'))
Input = tuple[str, Path]


def plain_stem(name: str, field: str, default: str, instead: str) -> str:
    """`name` if it can be a file name in a default path (`default`, e.g.
    ``runs/<name>_lockstep.mcap``), else a one-line ValueError naming `field` and the
    option that gives the path `instead`."""
    if PLAIN_STEM.fullmatch(name) is None or '..' in name:
        raise ValueError(
            f"`{field}` {name!r} must be a plain file name (letters, digits, '.', '_', '-'; "
            f"no '/', no '..', not starting with '.'): the default path {default} is made "
            f'of it; or pass {instead}'
        )
    return name


def _kind(mode: int) -> str:
    """What a file that is not a regular file is, in words."""
    kinds = (
        (stat.S_ISDIR, 'a directory'),
        (stat.S_ISFIFO, 'a FIFO'),
        (stat.S_ISCHR, 'a character device'),
        (stat.S_ISBLK, 'a block device'),
        (stat.S_ISSOCK, 'a socket'),
    )
    return next((word for test, word in kinds if test(mode)), 'a special file')


def _same_file(path: Path, other: Path) -> bool:
    with contextlib.suppress(OSError):
        return os.path.samefile(path, other)
    return False


def existing_ancestor(path: Path) -> Path:
    """The nearest of `path` and its parents that exists (absolute)."""
    path = path.absolute()
    while not path.exists():
        path = path.parent
    return path


def check_target(
    path: Path,
    param: str,
    force: bool,
    inputs: Sequence[Input] = (),
    *,
    suffix: str | None = None,
    parent_must_exist: bool = False,
    replaced: str = '',
) -> None:
    """Refuse (one-line ValueError naming `param`) to write the file `path` when

    - it does not end in `suffix` (if given);
    - it exists and is not a regular file (a directory, a FIFO, a device, a socket);
    - it is one of `inputs`, even with `force`;
    - it exists and `force` is false (`replaced`: a note on when it is replaced);
    - its directory is missing (`parent_must_exist`), not a directory, or not writable.
    """
    if suffix is not None and path.suffix != suffix:
        raise ValueError(
            f'`{param}` {path} must end in {suffix}: it names a {suffix} file, and a file of '
            'another kind (a scenario, a params file, a CSV) is never replaced by one'
        )
    try:
        mode = os.stat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):  # absent (or under a file: said below)
        mode = None
    if mode is not None:
        if not stat.S_ISREG(mode):
            kind = _kind(mode)
            raise ValueError(
                f'`{param}` {path} is {kind}, not a regular file: ucm writes only regular '
                f'files (--force does not replace {kind})'
            )
        for what, source in inputs:
            if _same_file(path, source):
                raise ValueError(
                    f'`{param}` {path} is {what}: it is never replaced, not even with --force'
                )
        if not force:
            note = f' ({replaced})' if replaced else ''
            raise ValueError(f'`{param}` {path} exists; pass --force to replace it{note}')
    parent = path.absolute().parent
    if parent_must_exist and not parent.is_dir():
        raise ValueError(f'`{param}` {path}: the directory {parent} does not exist')
    _check_writable(parent, path, param)


def check_directory(path: Path, param: str) -> None:
    """Refuse (one-line ValueError naming `param`) a directory to write files into that is
    a file, or cannot be made or written."""
    if path.exists() and not path.is_dir():
        raise ValueError(f'`{param}` {path} is not a directory')
    _check_writable(path, path, param)


def _check_writable(directory: Path, path: Path, param: str) -> None:
    """`directory` (of `path`) is, or can be made, a writable directory."""
    base = existing_ancestor(directory)
    if not base.is_dir():
        raise ValueError(f'`{param}` {path}: {base} is not a directory')
    if not os.access(base, os.W_OK | os.X_OK):
        raise ValueError(f'`{param}` {path}: cannot write in {base}')


# -- leases ---------------------------------------------------------------------------------
def try_lock(path: Path, note: str | None) -> tuple[TextIO | None, str]:
    """``(handle, '')`` if the lock file `path` was free (now held until the handle is
    closed), else ``(None, holder)`` with the note its holder wrote into it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle = open(path, 'a+')  # noqa: SIM115 (held by the caller)
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.seek(0)
        holder = handle.read().strip()
        handle.close()
        return None, holder
    if note is not None:
        handle.seek(0)
        handle.truncate()
        handle.write(note)
        handle.flush()
    return handle, ''


def _lock_file(out: Path) -> Path:
    """The lock file of the output `out` (its real path, so a symlink or ``..`` in the
    path names the same lock)."""
    key = hashlib.sha256(os.path.realpath(out).encode()).hexdigest()[:32]
    return LOCK_DIR / f'{key}.lock'


@contextlib.contextmanager
def lease_output(out: Path, note: str) -> Iterator[None]:
    """Hold the output path `out` while the body writes it; `note` (``pid N, run ID``) is
    what a refused run is told. A lease this process holds already is reused.

    Raises
    ------
    ValueError
        One line, naming the holder: another ucm process writes `out`.
    """
    lock = _lock_file(out)
    if lock in _HELD:
        yield
        return
    handle, holder = try_lock(lock, note)
    if handle is None:
        raise ValueError(
            f'`--out` {out} is being written by another ucm run ({holder or "?"}): two runs '
            'onto one file would lose one recording; choose another --out, or wait for that '
            'run to end'
        )
    _HELD.add(lock)
    try:
        yield
    finally:
        _HELD.discard(lock)
        handle.close()


@contextlib.contextmanager
def lease_free_name(directory: Path, stem: str, suffix: str, note: str) -> Iterator[Path]:
    """Hold the first free default path ``directory/stem suffix``, then ``stem-2``,
    ``stem-3``, ... (free: no file there and no other ucm run writing it) while the body
    writes it; yields the path. A default name never makes a second run fail and never
    replaces an earlier recording; ``--out`` names exactly one file instead."""
    for number in itertools.count(1):
        path = directory / f'{stem}{"" if number == 1 else f"-{number}"}{suffix}'
        if os.path.lexists(path):
            continue
        lock = _lock_file(path)
        handle, _ = try_lock(lock, note)
        if handle is None:
            continue
        if os.path.lexists(path):  # written between the check and the lock
            handle.close()
            continue
        _HELD.add(lock)
        try:
            yield path
        finally:
            _HELD.discard(lock)
            handle.close()
        return


# -- where a recording goes -------------------------------------------------------------------
def recording_path(out: Path, run_id: str) -> Path:
    """Where the recorder writes before the run is known to have recorded something:
    ``<stem>.<run id><suffix>`` next to `out` (same file system: the final rename is atomic)."""
    return out.with_name(f'{out.stem}.{run_id}{out.suffix or ".mcap"}')


def is_recording_path(path: Path, run_id: str) -> bool:
    """Whether `path` is a `recording_path` of run `run_id`: a file the launcher moves to
    its final name (`final_path`) once the run is over, so not the name to tell a user."""
    return bool(run_id) and Path(path).stem.endswith(f'.{run_id}')


def aside_path(out: Path, run_id: str, outcome: str) -> Path:
    """Where the recording of a run that did not end as asked (`outcome`: ``failed`` or
    ``interrupted``) is kept when `out` holds an earlier file:
    ``<stem>.<outcome>-<run id>.mcap``."""
    return out.with_name(f'{out.stem}.{outcome}-{run_id}{out.suffix or ".mcap"}')


def final_path(out: Path, run_id: str, replacing: bool, outcome: str) -> Path:
    """Where a run's recording ends up: `out`, unless the run would replace an existing
    `out` (`replacing`) and did not end as asked (`outcome` not empty): then `aside_path`,
    so that a good file is never replaced by a failed run's."""
    return aside_path(out, run_id, outcome) if replacing and outcome else out


# -- staged outputs ---------------------------------------------------------------------------
class StagedOutputs:
    """Files a command writes into hidden staging directories beside their targets, then
    checks all together (`check_target`) and moves into place (`publish`), so that a refusal
    leaves every file as it was. Use as a context manager: the staging directories go at
    the end."""

    def __init__(self, force: bool, inputs: Sequence[Input] = ()) -> None:
        self.force, self.inputs = force, inputs
        self._stages: list[tuple[Path, Path, str]] = []  # (staging dir, target dir, param)
        self._stack = contextlib.ExitStack()

    def __enter__(self) -> StagedOutputs:
        return self

    def __exit__(self, *exc) -> None:
        self._stack.close()

    def stage(self, target_dir: Path, param: str) -> Path:
        """A staging directory whose files go to `target_dir` (created at `publish` if it
        is missing); the staging directory sits in the nearest existing one, so every move
        is a rename on one file system."""
        where = existing_ancestor(target_dir)
        tmp = self._stack.enter_context(tempfile.TemporaryDirectory(prefix='.ucm-', dir=where))
        self._stages.append((Path(tmp), target_dir, param))
        return Path(tmp)

    def _moves(self) -> list[tuple[Path, Path, str]]:
        return [
            (made, target / made.name, param)
            for tmp, target, param in self._stages
            for made in sorted(tmp.iterdir())
        ]

    def publish(self) -> list[Path]:
        """Check every file made against its target, then move them all into place; the
        targets, in order. Raises ValueError (one line) before moving anything."""
        moves = self._moves()
        for _, target, param in moves:
            check_target(target, param, self.force, self.inputs)
        for made, target, _ in moves:
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(made, target)
        return [target for _, target, _ in moves]
