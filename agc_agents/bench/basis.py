"""What each results row rests on, and why a row cannot be set beside the paper's.

The table's last column says it for every row, from the records' own config (the team's
options resolved against its defaults, the env's altitude and success radius), so a
row changed by ``--set`` says so:

- AGC-VLN: where GOAL comes from (``oracle GOAL``: drawn at the episode's goal, as
  released; ``perceived GOAL``: the UAV's own localisation) and whether the CAR/GOAL
  pixels are stated in the path prompt;
- SPF: the success rule is the release's 3D one, which a drone held at a fixed altitude
  more than the radius above the target cannot meet: 0 % by construction, not
  comparable with the paper's 20 %;
- UGV-only: whether the driver is told the goal's distance and bearing each decision
  (ours; the paper does not say its baseline was).
"""

from __future__ import annotations

from typing import Any

from agc_agents.bench.records import EpisodeRecord


def team_config_of(record: EpisodeRecord) -> Any:
    """The team config a record was run with (its options resolved against the team's
    defaults), None if the team or its options are unknown."""
    from agc_agents.team import team_config

    try:
        return team_config(record.team, **dict(record.config.get("team_options") or {}))
    except (KeyError, ValueError):
        return None


def _uav_altitude(record: EpisodeRecord) -> float | None:
    env = record.config.get("env") or {}
    alt = (record.config.get("env_overrides") or {}).get("uav_altitude", env.get("uav_altitude"))
    if alt is None:
        traj = record.agents.get("uav")
        if traj is not None and traj.trajectory:
            alt = traj.trajectory[0][3]
    return None if alt is None else float(alt)


def row_basis(record: EpisodeRecord) -> str:
    """The basis note of the row ``record`` belongs to (empty when there is nothing to say)."""
    c = team_config_of(record)
    if c is None:
        return ""
    parts: list[str] = []
    if hasattr(c, "goal_source"):  # AGC-VLN
        if c.goal_source == "episode":
            goal = "oracle GOAL (drawn at the episode's goal)"
        else:
            goal = "perceived GOAL (the UAV's own localisation)"
        pixels = "CAR/GOAL pixels in the prompt" if c.coords_in_prompt else "no pixels in prompt"
        parts.append(f"{goal}, {pixels}")
        if c.goal_source == "episode" and c.coords_in_prompt and c.annotation == "full":
            parts[-1] += ", as released"
        elif c.annotation != "full":
            parts.append(f"annotation {c.annotation}")
    if record.team == "uav-spf":
        alt = _uav_altitude(record)
        if alt is not None and alt - c.uav.target_z > record.success_radius:
            parts.append(
                f"not comparable: 3D success rule at a fixed {alt:.0f} m, which SPF cannot "
                "meet (0 % by construction)"
            )
    if hasattr(c, "goal_in_prompt"):  # the UGV-only driver
        if c.goal_in_prompt:
            parts.append("not comparable: the driver is given the goal's distance and bearing")
        else:
            parts.append("no goal bearing: hood camera only")
    if getattr(c, "instruction_in_prompt", False):
        parts.append("instruction sent")
    return "; ".join(parts)
