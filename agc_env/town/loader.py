"""``load_town``: a dressed town by name, ``.xodr`` path or procedural spec, cached."""

from __future__ import annotations

import functools
import importlib.resources
import os
import warnings
from pathlib import Path

from agc_env.town.city import dress_town
from agc_env.town.model import Town
from agc_env.town.opendrive import OpenDriveError, parse_opendrive

PACKAGED = {"town10hd": "Town10HD.xodr", "town01": "Town01.xodr"}
"""Names of the maps shipped in ``agc_env/data`` (lower case) and their files."""


class TownLoadError(ValueError):
    """A town that cannot be loaded: unknown name, unreadable or malformed map."""


class TownLoadWarning(UserWarning):
    """A town loaded, but something of the map was left out (see :class:`LoadReport`)."""


def load_town(name_or_path: str | os.PathLike = "town10hd", seed: int | None = None) -> Town:
    """Load a dressed :class:`Town`.

    ``name_or_path`` is a packaged map name (``"town10hd"``, ``"town01"``, any case), a
    path to an OpenDRIVE ``.xodr`` file, ``"procedural"`` (generated from ``seed``,
    default 0) or ``"procedural:SEED"``. ``seed`` seeds the dressing of real maps (default 0, so
    Town10HD is always the same town). Towns are cached per process and must be treated
    as immutable. A file is read as an OpenDRIVE document, nothing else. Raises
    :class:`TownLoadError` naming the map and the problem; warns
    (:class:`TownLoadWarning`) when lanes of the map have no surface here. The town's
    :attr:`~Town.report` says what was imported.
    """
    spec = os.fspath(name_or_path).strip()
    low = spec.lower()
    if low == "procedural" or low.startswith("procedural:"):
        tail = spec.split(":", 1)[1].strip() if ":" in spec else ""
        try:
            town_seed = int(tail) if tail else (0 if seed is None else int(seed))
        except ValueError:
            raise TownLoadError(f"{spec!r}: the procedural seed must be an integer") from None
        return _procedural(town_seed)
    dress_seed = 0 if seed is None else int(seed)
    if low in PACKAGED:
        return _packaged(PACKAGED[low], dress_seed)
    path = Path(spec).expanduser()
    if not path.exists():
        known = ", ".join(sorted(PACKAGED))
        raise TownLoadError(
            f"{spec!r}: no such map file; use {known}, 'procedural[:SEED]' or an .xodr path"
        )
    if not path.is_file():
        raise TownLoadError(f"{spec}: not a regular file (an .xodr map file is needed)")
    path = path.resolve()
    stat = path.stat()
    return _from_file(str(path), stat.st_mtime_ns, stat.st_size, dress_seed)


def packaged_path(filename: str) -> Path:
    """The file of a packaged map (``PACKAGED`` values)."""
    try:
        p = Path(str(importlib.resources.files("agc_env").joinpath("data", filename)))
        if p.is_file():
            return p
    except (TypeError, OSError):  # namespace-style (stale editable) installs
        pass
    return Path(__file__).resolve().parents[1] / "data" / filename


@functools.lru_cache(maxsize=16)
def _packaged(filename: str, seed: int) -> Town:
    where = f"agc_env/data/{filename}"
    try:
        data = packaged_path(filename).read_bytes()
    except OSError as exc:
        raise TownLoadError(f"packaged map {filename}: cannot read it ({exc})") from exc
    return _build(data, Path(filename).stem, where, seed)


@functools.lru_cache(maxsize=16)
def _from_file(path: str, mtime_ns: int, size: int, seed: int) -> Town:
    del mtime_ns, size  # part of the cache key only: a changed file is re-read
    return _build(Path(path), Path(path).stem, path, seed)


def _build(source: bytes | Path, name: str, where: str, seed: int) -> Town:
    """Parse (the file's content only, as XML), report what was dropped, dress."""
    try:
        town = parse_opendrive(source, name=name, where=where)
    except OpenDriveError as exc:
        raise TownLoadError(str(exc)) from exc
    for message in town.report.warnings if town.report else ():
        warnings.warn(message, TownLoadWarning, stacklevel=4)
    town = dress_town(town, seed)
    town.source = where
    return town


@functools.lru_cache(maxsize=16)
def _procedural(seed: int) -> Town:
    from agc_env.town.procedural import generate_town

    return generate_town(seed)
