"""AGC-VLN with the offline VLM reaches the target on most Town10HD episodes (slow)."""

import pytest

import agc_env
from agc_agents import make_team

EPISODES = range(5)


@pytest.mark.slow
def test_agc_vln_reaches_most_targets():
    successes = 0
    for episode in EPISODES:
        env = agc_env.parallel_env(suite="town10hd", episodes=episode, seed=0)
        team = make_team("agc-vln")
        observations, infos = env.reset(seed=0)
        team.reset(infos)
        while env.agents:
            observations, _, _, _, infos = env.step(team.act(observations, infos))
        successes += infos["uav"]["success"] or infos["ugv"]["success"]
    # measured 5 of 5 (see docs/protocol.md); the floor leaves room for one miss
    assert successes >= 4
