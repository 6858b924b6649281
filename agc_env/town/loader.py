"""``load_town``: a dressed town by name, ``.xodr`` path or procedural spec, cached.

Towns are cached twice: per process (the same object for the same spec), and on disk
(:mod:`agc_env.cache`, ``$AGC_VLN_CACHE/towns``), keyed by the map's content hash, the
dressing seed, the project's version and the town code, so the bench workers of a
machine import and dress a town once.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.resources
import os
import pickle
import warnings
from collections.abc import Callable
from pathlib import Path

from agc_env.cache import atomic_write, cache_dir, cache_key
from agc_env.town.city import dress_town
from agc_env.town.model import Town
from agc_env.town.opendrive import OpenDriveError, parse_opendrive, read_xodr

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
    default 0), ``"procedural:SEED"`` or ``"procedural:SEED:COLSxROWS"`` (a grid of that
    many blocks; the default is 4x3, about 20,000 m2 of driving lanes). ``seed`` seeds
    the dressing of real maps (default 0, so Town10HD is always the same town). Towns
    are cached per process and on disk (see the module docstring) and must be treated
    as immutable. A file is read as an OpenDRIVE document, nothing else. Raises
    :class:`TownLoadError` naming the map and the problem; warns
    (:class:`TownLoadWarning`, once per process and map file) when lanes that may
    matter have no surface here (:attr:`LoadReport.warnings`). The town's
    :attr:`~Town.report` says what was imported, also ``agc-vln town NAME``.
    """
    spec = os.fspath(name_or_path).strip()
    low = spec.lower()
    if low == "procedural" or low.startswith("procedural:"):
        seed_text, _, size_text = (spec.split(":", 1)[1] if ":" in spec else "").partition(":")
        try:
            town_seed = int(seed_text) if seed_text.strip() else (0 if seed is None else int(seed))
            size = tuple(int(v) for v in size_text.lower().split("x")) if size_text else None
            if size is not None and (len(size) != 2 or min(size) < 1):
                raise ValueError
        except ValueError:
            raise TownLoadError(
                f"{spec!r}: expected 'procedural[:SEED[:COLSxROWS]]' with integers,"
                " e.g. 'procedural:7' or 'procedural:7:8x6'"
            ) from None
        return _procedural(town_seed, size)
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
    return _from_xodr(data, Path(filename).stem, where, seed)


@functools.lru_cache(maxsize=16)
def _from_file(path: str, mtime_ns: int, size: int, seed: int) -> Town:
    del mtime_ns, size  # part of the cache key only: a changed file is re-read
    try:
        data = read_xodr(path)
    except OpenDriveError as exc:
        raise TownLoadError(str(exc)) from exc
    return _from_xodr(data, Path(path).stem, path, seed)


def _from_xodr(data: bytes, name: str, where: str, seed: int) -> Town:
    """Parse (the file's content only, as XML) and dress, or take both from the disk
    cache (keyed by the document's hash); report what was dropped."""

    def build() -> Town:
        try:
            town = parse_opendrive(data, name=name, where=where)
        except OpenDriveError as exc:
            raise TownLoadError(str(exc)) from exc
        return dress_town(town, seed)

    digest = hashlib.sha256(data).hexdigest()
    town = cached_town(("xodr", digest, seed), build)
    town.name, town.source = name, where
    if town.report is not None:
        town.report = dataclasses.replace(town.report, source=where)
        if (where, digest) not in _WARNED:  # once per process per map file
            _WARNED.add((where, digest))
            for message in town.report.warnings:
                warnings.warn(message, TownLoadWarning, stacklevel=4)
    return town


_WARNED: set[tuple[str, str]] = set()


@functools.lru_cache(maxsize=16)
def _procedural(seed: int, size: tuple[int, int] | None = None) -> Town:
    from agc_env.town.procedural import ProceduralTownConfig, generate_town

    key = ("procedural", seed, size, repr(ProceduralTownConfig()))
    return cached_town(key, lambda: generate_town(seed, size=size))


# -- the disk cache ------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def _code_hash() -> str:
    """A hash of the town package's source: a cached town is only reused by the code that
    built it (the project's version alone would not change while it is developed)."""
    h = hashlib.sha256()
    for f in sorted(Path(__file__).resolve().parent.glob("*.py")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def cached_town(key: tuple, build: Callable[[], Town]) -> Town:
    """The town for ``key`` from the disk cache (:mod:`agc_env.cache`, folder ``towns``),
    else ``build()`` it and store it there. Bench workers on one machine build a town
    once. An unreadable entry is rebuilt (and said so); a cache that cannot be written
    only costs the rebuild next time."""
    folder = cache_dir("towns")
    if folder is None:
        return build()
    path = folder / f"{cache_key('town', _code_hash(), *key)}.pkl"
    try:
        blob = path.read_bytes()
    except OSError:
        blob = None
    if blob:
        try:
            town = pickle.loads(blob)
            if isinstance(town, Town):
                return town
            raise TypeError(f"holds a {type(town).__name__}")
        except Exception as exc:  # a truncated or foreign file: rebuild it
            warnings.warn(
                f"{path}: unreadable town cache entry ({exc!r}); rebuilding it",
                TownLoadWarning,
                stacklevel=3,
            )
    town = build()
    atomic_write(path, pickle.dumps(town, protocol=pickle.HIGHEST_PROTOCOL))
    return town
