"""Which episodes an env runs: one ``suite`` / ``episodes`` argument pair for every env.

The ParallelEnv (:func:`agc_env.parallel_env`) and the Gymnasium views
(:mod:`agc_env.gym`) take the same two arguments with the same meaning:

- ``suite``: a suite name (see :func:`agc_env.load_suite`) or a list of names, whose
  scenarios are concatenated into one pool; an episode index is a position in that pool
  (for one suite: the suite's own 0-based index, as in the benchmark's records).
- ``episodes``: an int runs that episode at every reset; a list draws one of them per
  reset with the reset's seed; None draws from the whole pool.
- ``reset(options={"episode": i})`` runs pool index ``i`` (any index of the pool, in or
  out of the selection); ``options={"scenario": s}`` runs a :class:`Scenario` or its dict.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from agc_env.scenario import Scenario, SuiteError, load_suite

Episodes = int | Sequence[int] | None
"""The type of the ``episodes`` argument."""


class EpisodeSelection:
    """The pool of scenarios of ``suite`` and the indices ``episodes`` selects from it.

    Attributes:
        suites: the suite names, in pool order.
        pool: every scenario of the suites, concatenated.
        indices: the selected pool indices (at least one).
    """

    def __init__(self, suite: str | Sequence[str], episodes: Episodes):
        self.suites = [suite] if isinstance(suite, str) else [str(s) for s in suite]
        if not self.suites:
            raise SuiteError("suite is empty: give a suite name or a list of names")
        self.pool: list[Scenario] = [s for name in self.suites for s in load_suite(name)]
        if episodes is None:
            self.indices = list(range(len(self.pool)))
        else:
            raw = [episodes] if np.isscalar(episodes) else list(episodes)
            self.indices = [self._index(i) for i in raw]
        if not self.indices:
            raise SuiteError("episodes is empty: give an index, a list of indices or None")

    @property
    def fixed(self) -> bool:
        """True when one episode is selected (no draw at reset)."""
        return len(self.indices) == 1

    @property
    def scenarios(self) -> list[Scenario]:
        """The selected scenarios, in selection order."""
        return [self.pool[i] for i in self.indices]

    def _index(self, i: Any) -> int:
        if isinstance(i, bool) or not float(i).is_integer():
            raise SuiteError(f"episode index must be an integer, got {i!r}")
        i = int(i)
        if not 0 <= i < len(self.pool):
            names = ", ".join(repr(s) for s in self.suites)
            raise SuiteError(f"episode {i} out of range: {names} has {len(self.pool)} (0-based)")
        return i

    def scenario(self, index: Any) -> Scenario:
        """Pool scenario ``index``; a :class:`SuiteError` when out of range."""
        return self.pool[self._index(index)]

    def draw(self, rng: np.random.Generator) -> int:
        """A selected pool index drawn with ``rng`` (no draw when only one is selected)."""
        if self.fixed:
            return self.indices[0]
        return self.indices[int(rng.integers(len(self.indices)))]


def resolve_episodes(episodes: Episodes, episode: Any, owner: str) -> Episodes:
    """``episodes``, or the deprecated ``episode`` argument it replaced (with a warning)."""
    if episode is None:
        return episodes
    warnings.warn(
        f"{owner}(episode=...) is deprecated since agc-vln 0.2 and will be removed in 0.3:"
        " use episodes=... (same meaning: an index, a list to draw from, or None)",
        DeprecationWarning,
        stacklevel=_user_stacklevel(),
    )
    return episode


def _user_stacklevel() -> int:
    """The ``stacklevel`` of the first caller outside ``agc_env`` (the user's line)."""
    level, frame = 1, sys._getframe(1)
    while frame is not None and frame.f_globals.get("__name__", "").startswith("agc_env"):
        level, frame = level + 1, frame.f_back
    return level


def scenario_option(options: dict[str, Any]) -> Scenario | None:
    """The :class:`Scenario` in ``reset(options={"scenario": ...})`` (a dict is parsed)."""
    sc = options.get("scenario")
    return Scenario.from_dict(sc) if isinstance(sc, dict) else sc
