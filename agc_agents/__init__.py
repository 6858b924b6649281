"""agc_agents: the AGC-VLN method and its baselines as policies for ``agc_env``.

``make_team("agc-vln", vlm=...)`` builds a :class:`TeamPolicy` (names: :func:`list_teams`);
:class:`Policy` is the per-agent interface and :class:`Team` combines any two.
:func:`register_team` adds a team of your own to ``make_team`` and ``agc-vln bench``.

Names are imported on first use, so ``import agc_agents.vlm`` stays light.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "Policy": "agc_agents.policy",
    "TeamPolicy": "agc_agents.policy",
    "Team": "agc_agents.policy",
    "make_team": "agc_agents.team",
    "list_teams": "agc_agents.team",
    "register_team": "agc_agents.team",
    "team_config": "agc_agents.team",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'agc_agents' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
