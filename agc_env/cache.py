"""The project's disk cache: one directory, keys from content and version, atomic writes.

The directory is ``$AGC_VLN_CACHE`` (default ``~/.cache/agc-vln``); ``AGC_VLN_CACHE=off``
(or an empty value) turns disk caching off. Entries are written to a temporary file in
the same directory and renamed into place, so concurrent bench workers never read a
half-written entry (the last of two identical writes wins). Nothing secret belongs here.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from pathlib import Path

ENV_VAR = "AGC_VLN_CACHE"
_OFF = ("", "0", "off", "none", "false")


def cache_dir(*sub: str) -> Path | None:
    """The cache directory (``sub`` folders below it, created), or None when disk caching
    is off or the directory cannot be created."""
    root = os.environ.get(ENV_VAR)
    if root is None:
        base = Path.home() / ".cache" / "agc-vln"
    elif root.strip().lower() in _OFF:
        return None
    else:
        base = Path(root).expanduser()
    path = base.joinpath(*sub)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return path


def cache_key(*parts: object) -> str:
    """A stable hex key (32 characters) of ``parts`` and the project's version."""
    from agc_env import __version__

    h = hashlib.sha256(f"agc-vln {__version__}".encode())
    for p in parts:
        h.update(b"\x00")
        h.update(p if isinstance(p, bytes) else repr(p).encode())
    return h.hexdigest()[:32]


def atomic_write(path: Path, data: bytes) -> bool:
    """Write ``data`` to ``path`` atomically (temporary file + rename); False (and no
    file) if the disk refused, so that a full or read-only cache never stops a run."""
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError:
        return False
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
        return True
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        return False
