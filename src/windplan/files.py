"""Writing files so that a reader never sees a half-written one: :func:`atomic_path`.

Every stage writes its results through this one helper (flow shards, flight logs, plans,
surrogate files, the OSM download cache), so they all behave alike: the data goes to a
temporary file with a unique name in the target's folder, is flushed to disk, gets the mode
an ordinary ``open(path, "w")`` would give it (``0o666`` less the umask), and only then
replaces the target in one rename. If writing fails, the temporary file is removed and
an existing target is left as it was. :func:`read_json` reads such a file back with one-line errors.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import Any

TEMP_SUFFIX = ".tmp"


def _new_temp(path: Path) -> Path:
    """Create an empty, unique ``.<name>.<random>.tmp`` next to ``path`` (umask-respecting mode)."""
    while True:
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}{TEMP_SUFFIX}")
        try:
            # os.open applies the umask to 0o666, as open() does; mkstemp would make it private (0o600).
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return tmp
        except FileExistsError:
            continue


def _fsync(path: Path, directory: bool = False) -> None:
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        if directory:  # some platforms cannot open a folder; the rename itself is still atomic
            return
        raise
    try:
        os.fsync(fd)
    except OSError:
        if not directory:
            raise
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path to write ``path``'s new content to; it becomes ``path`` when the block ends.

    ::

        with atomic_path("plan.json") as tmp:
            tmp.write_text(text)
        with atomic_path("flow.h5") as tmp, h5py.File(tmp, "w") as f:
            ...

    The parent folder is created if needed. The temporary file exists (empty) when the block
    starts and ends in ``.tmp`` (a glob for ``*.h5`` or ``*.json`` never sees it); writers that
    append a suffix to names (``numpy.savez``) must be given an open file instead of the path.
    On an exception the temporary file is removed and the exception propagates.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = _new_temp(target)
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync(target.parent, directory=True)


def read_json(path: str | os.PathLike[str], what: str, *, error: type[Exception] = ValueError,
              missing: str | None = None) -> Any:
    """The JSON content of ``path``; a missing or unreadable file is one line of ``error`` naming ``what``.

    ``missing`` replaces the message for a file that does not exist (e.g. to say how to make it).
    """
    name = os.fspath(path)
    try:
        with open(name, encoding="utf-8") as fh:
            return json.load(fh)
    except FileNotFoundError:
        raise error(missing or f"{what} {name!r} does not exist") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise error(f"{what} {name!r} is not readable JSON: {exc}") from None
