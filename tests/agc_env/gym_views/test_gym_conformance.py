"""Both views against Gymnasium's and SB3's checkers, vector envs, SB3 PPO, seeding,
pickling, registration and malformed actions."""

from __future__ import annotations

import pickle
import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gym_envs import FAST, checked, uav, ugv
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env, data_equivalence
from gymnasium.wrappers.vector import RecordEpisodeStatistics

from agc_env.gym import ENV_IDS, UGVNavEnv, path_feature_size, register_envs

UGV_OBS = ["image", "map", "vector", "dict"]


@pytest.mark.parametrize("action_mode", ["continuous", "discrete"])
@pytest.mark.parametrize("obs_mode", UGV_OBS)
def test_ugv_nav_passes_checkers(obs_mode, action_mode):
    env = ugv(obs_mode=obs_mode, action_mode=action_mode, obs_keys=("image", "map", "vector"))
    checked(env)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("action_mode", ["continuous", "discrete"])
@pytest.mark.parametrize("obs_mode", ["image", "vector", "dict"])
def test_uav_search_passes_checkers(obs_mode, action_mode):
    env = uav(obs_mode=obs_mode, action_mode=action_mode, observe_goal=obs_mode == "vector")
    checked(env)


def _rollout(env, seed: int, n: int):
    out = [env.reset(seed=seed)]
    env.action_space.seed(seed)
    for _ in range(n):
        step = env.step(env.action_space.sample())
        out.append(step)
        if step[2] or step[3]:
            out.append(env.reset())
    return out


@pytest.mark.parametrize("make", [ugv, uav], ids=["ugv", "uav"])
def test_determinism_by_seed(make):
    a = _rollout(make(obs_mode="dict" if make is uav else "vector", episodes=None), 7, 30)
    b = _rollout(make(obs_mode="dict" if make is uav else "vector", episodes=None), 7, 30)
    assert data_equivalence(a, b, exact=True)
    c = _rollout(make(obs_mode="dict" if make is uav else "vector", episodes=None), 8, 30)
    assert not data_equivalence(a, c)


@pytest.mark.parametrize("make", [ugv, uav], ids=["ugv", "uav"])
def test_pickle_round_trip(make):
    env = make(obs_mode="dict" if make is uav else "vector")
    clone = pickle.loads(pickle.dumps(env))
    assert data_equivalence(env.reset(seed=2), clone.reset(seed=2))
    action = env.action_space.sample()
    assert data_equivalence(env.step(action), clone.step(action))


def test_registration():
    register_envs()
    register_envs()  # idempotent
    for env_id, entry in ENV_IDS.items():
        assert gymnasium.spec(env_id).entry_point == entry
    env = gymnasium.make("UGVNav-v0", episodes=0, time_limit=5.0, config_overrides=FAST)
    assert isinstance(env.unwrapped, UGVNavEnv) and env.unwrapped.sim.time_budget == 5.0


def test_import_agc_env_registers_the_ids():
    code = (
        f"import gymnasium, agc_env; assert all(i in gymnasium.registry for i in {list(ENV_IDS)!r})"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_async_vector_env_in_subprocesses():
    kw = {"episodes": [0, 1], "time_limit": 3.0, "config_overrides": FAST}
    fns = [lambda: gymnasium.make("agc_env:UGVNav-v0", **kw) for _ in range(2)]
    # "spawn": fresh interpreters, so "agc_env:" must import and register by itself.
    envs = RecordEpisodeStatistics(gymnasium.vector.AsyncVectorEnv(fns, context="spawn"))
    try:
        obs, info = envs.reset(seed=[0, 1])
        assert obs.shape == (2, path_feature_size(5)) and len(info["waypoints"]) == 2
        truncated, returns = [], np.zeros(2)
        for _ in range(31):  # 3 s at 0.1 s per decision: both truncate, then autoreset
            obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
            returns += rew
            truncated.append(trunc.copy())
            if trunc.all():
                np.testing.assert_allclose(info["episode"]["r"], returns, rtol=1e-5)
                assert list(info["episode"]["l"]) == [30, 30]
        assert [bool(t.all()) for t in truncated] == [False] * 29 + [True, False]
        assert obs.shape == (2, path_feature_size(5)) and rew.dtype == np.float64
    finally:
        envs.close()


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_record_episode_statistics_in_a_sync_vector_loop(env_id):
    """A CleanRL-style loop: RecordEpisodeStatistics over SyncVectorEnv, reading
    ``infos["episode"]["r"]`` wherever ``"episode"`` is in the infos. The reset info's
    scenario facts once sat under that key (and the loop failed on them)."""
    kw = {"episodes": [0, 1], "time_limit": 1.0, "config_overrides": FAST}
    if env_id == "UAVSearch-v0":
        kw.update(obs_mode="vector", frame_skip=5)  # 0.25 s decisions: 4 per episode
    envs = RecordEpisodeStatistics(
        gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make(env_id, **kw)] * 2)
    )
    envs.action_space.seed(0)
    _, infos = envs.reset(seed=0)
    assert "episode" not in infos and infos["scenario"]["id"].shape == (2,)
    running, finished = np.zeros(2), []
    for _ in range(25):
        _, reward, term, trunc, infos = envs.step(envs.action_space.sample())
        running += reward
        if "episode" in infos:
            for i in np.flatnonzero(infos["_episode"]):
                finished.append(float(infos["episode"]["r"][i]))
                assert finished[-1] == pytest.approx(running[i], rel=1e-5)
        running[term | trunc] = 0.0
    envs.close()
    assert len(finished) >= 4  # at least two episodes per sub-env


PPO_CASES = {
    # CNN + vector Dict observation, discrete actions
    "ugv-dict": lambda: ugv(obs_mode="dict", obs_keys=("image", "vector")),
    # CNN + vector Dict observation, continuous actions
    "uav-dict": lambda: uav(obs_mode="dict"),
    # MLP on the vector, continuous actions
    "uav-vector": lambda: uav(obs_mode="vector", observe_goal=True),
}


def _ppo(make, n_steps: int, **kw) -> None:
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)  # small nets: threads only contend with the simulator
    env = make()
    policy = "MultiInputPolicy" if isinstance(env.observation_space, spaces.Dict) else "MlpPolicy"
    model = PPO(policy, env, n_steps=n_steps, seed=0, device="cpu", **kw)
    model.learn(total_timesteps=n_steps)
    assert model.num_timesteps == n_steps


@pytest.mark.parametrize("view", ["ugv-dict", "uav-vector"])
def test_sb3_ppo_runs(view):
    """One short rollout and update: the default run's check (2,048 steps: -m slow)."""
    _ppo(PPO_CASES[view], n_steps=32, batch_size=32, n_epochs=1)


@pytest.mark.slow
@pytest.mark.parametrize("view", ["ugv-dict", "uav-dict"])
def test_sb3_ppo_2048_steps(view):
    _ppo(PPO_CASES[view], n_steps=2048)


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_check_env_render_modes_through_the_spec(env_id):
    """Gymnasium's render check re-makes the env from its spec in every render mode
    (``"human"`` too) and checks what ``render()`` returns."""
    pytest.importorskip("matplotlib")
    env = gymnasium.make(env_id, episodes=0, time_limit=2.0, image_size=36, config_overrides=FAST)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", 'render_mode="human": matplotlib backend')
        check_env(env.unwrapped, skip_render_check=False)
    frame = gymnasium.make(
        env_id, episodes=0, render_mode="rgb_array", image_size=36, config_overrides=FAST
    )
    frame.reset(seed=0)
    h, w, _ = frame.render().shape
    assert h % 2 == 0 and w % 2 == 0


@pytest.mark.parametrize(
    "make, action, error, message",
    [
        (ugv, 7, ValueError, r"integer in \[0, 6\].*got 7"),
        (ugv, -1, ValueError, r"integer in \[0, 6\].*got -1"),
        (ugv, 2.5, TypeError, r"integer in \[0, 6\]"),
        (ugv, "forward", TypeError, r"integer in \[0, 6\]"),
        (uav, np.zeros((2, 2)), ValueError, r"shape \(4,\).*2, 2"),
        (uav, "up", TypeError, r"shape \(4,\)"),
        (uav, 0.5, ValueError, r"shape \(4,\).*shape \(\)"),
    ],
    ids=["ugv-7", "ugv-negative", "ugv-float", "ugv-string", "uav-2x2", "uav-string", "uav-scalar"],
)
def test_malformed_actions_are_clear_errors(make, action, error, message):
    env = make(obs_mode="vector", episodes=0)
    with pytest.raises(RuntimeError, match=r"before reset\(\)"):
        env.step(env.action_space.sample())
    env.reset(seed=0)
    with pytest.raises(error, match=message):
        env.step(action)
    env.step(np.array([3]) if make is ugv else [0.0, 0.0, 1.0, 0.0])  # fine: one element
