"""AGC-VLN with a real VLM through litellm (Gemini, OpenAI, a local vLLM or Ollama server).

Not run in CI: it needs a model. Configure it with environment variables:

- ``AGC_VLN_MODEL``: a litellm model string, e.g. ``gemini/gemini-2.0-flash``,
  ``openai/gpt-4o``, ``hosted_vllm/Qwen/Qwen2.5-VL-7B-Instruct``, ``ollama_chat/qwen2.5vl``;
- ``AGC_VLN_API_BASE``: the server URL for self-hosted models
  (``http://localhost:8000/v1`` for vLLM, ``http://localhost:11434`` for Ollama);
- the provider's own key variable, read by litellm: ``GEMINI_API_KEY``, ``OPENAI_API_KEY``.

Replies are cached on disk (``--cache``), so a second run replays at no cost. Latency is
the calls' measured time here (``--latency measured``); use ``fixed`` for reproducibility.

    AGC_VLN_MODEL=gemini/gemini-2.0-flash GEMINI_API_KEY=... python examples/real_vlm.py
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import agc_env
from agc_agents import make_team
from agc_agents.vlm.cache import CachedClient
from agc_agents.vlm.litellm_client import LiteLLMClient


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episode", type=int, default=0)
    parser.add_argument("--team", default="agc-vln")
    parser.add_argument("--latency", default="measured", choices=["fixed", "measured", "none"])
    parser.add_argument("--cache", default="runs/vlm_cache.sqlite")
    parser.add_argument(
        "--instruction",
        action="store_true",
        help="send the instruction text (the original protocol does not)",
    )
    args = parser.parse_args()
    model = os.environ.get("AGC_VLN_MODEL")
    if not model:
        print("set AGC_VLN_MODEL (and the provider's key variable); see the docstring")
        return 2
    client = CachedClient(
        LiteLLMClient(model, api_base=os.environ.get("AGC_VLN_API_BASE"), timeout=60.0),
        args.cache,
    )
    options = {"latency.mode": args.latency, "instruction_in_prompt": args.instruction}
    team = make_team(args.team, vlm=client, **options)
    env = agc_env.parallel_env(suite="town10hd", episodes=args.episode, seed=0)
    observations, infos = env.reset(seed=0)
    team.reset(infos)
    while env.agents:
        observations, rewards, terminations, truncations, infos = env.step(
            team.act(observations, infos)
        )
    log = team.episode_log()
    for agent in ("uav", "ugv"):
        stats = log[agent].get("vlm", {}).get("stats", {})
        print(
            f"{agent}: success={infos[agent]['success']} "
            f"distance={infos[agent]['distance']:.1f} m VLM {json.dumps(stats)}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
