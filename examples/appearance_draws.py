"""Render docs/env.md's picture of one episode under six appearance draws, both cameras.

The draws are the first seeds whose weather is, in turn, clear, overcast, rain, fog,
dusk and clear again (the ``varied`` distribution of ``agc_env.sensors.appearance``);
each tile shows the downward view above the hood view, labelled with what was drawn.

    python examples/appearance_draws.py --episode 0
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

import agc_env
from agc_env.config import AppearanceConfig
from agc_env.seeding import stream
from agc_env.sensors.appearance import draw

OUT = Path(__file__).resolve().parents[1] / "docs" / "images" / "appearance_draws.png"
WANTED = ("clear", "overcast", "rain", "fog", "dusk", "clear")
TILE_W = 480


def kind(cond) -> str:
    return "dusk" if cond.dusk > 0 else cond.weather


def pick_seeds(wanted=WANTED, limit: int = 5000) -> list[int]:
    """The first seeds whose ``varied`` draw is each of ``wanted`` in turn."""
    cfg, seeds = AppearanceConfig(), []
    for name in wanted:
        seeds.append(
            next(
                s
                for s in range(limit)
                if s not in seeds and kind(draw(cfg, stream(s, "appearance"))) == name
            )
        )
    return seeds


def label(img: np.ndarray, lines: list[str]) -> None:
    y = 18
    for text in lines:
        for color, width in (((0, 0, 0), 3), ((255, 255, 255), 1)):
            cv2.putText(
                img, text, (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.45, color, width, cv2.LINE_AA
            )
        y += 18


def tile(obs: dict, cond) -> np.ndarray:
    down = obs["uav"]["image"]
    fwd = obs["ugv"]["image"]
    d = cv2.resize(
        down, (TILE_W, TILE_W * down.shape[0] // down.shape[1]), interpolation=cv2.INTER_AREA
    )
    f = cv2.resize(
        fwd, (TILE_W, TILE_W * fwd.shape[0] // fwd.shape[1]), interpolation=cv2.INTER_AREA
    )
    out = np.vstack([d, f])
    label(
        out,
        [
            f"{kind(cond)}: sun at {cond.sun_azimuth_deg:.0f}, {cond.sun_elevation_deg:.0f} deg up",
            f"cloud {cond.overcast:.2f}  fog {cond.fog:.2f}  rain {cond.rain:.2f}",
            f"{cond.exposure:+.2f} EV  {cond.color_temperature:.0f} K  JPEG q{cond.jpeg_quality}",
        ],
    )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episode", type=int, default=0)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)

    env = agc_env.parallel_env(episodes=args.episode)
    tiles = []
    for seed in pick_seeds():
        obs, infos = env.reset(seed=seed)
        tiles.append(tile(obs, env.unwrapped.sim.appearance))
        print(f"seed {seed}: {infos['uav']['appearance']['weather']}")
    gap = np.full((tiles[0].shape[0], 6, 3), 255, np.uint8)
    rows = [np.hstack([tiles[i], gap, tiles[i + 1], gap, tiles[i + 2]]) for i in (0, 3)]
    picture = np.vstack([rows[0], np.full((6, rows[0].shape[1], 3), 255, np.uint8), rows[1]])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), cv2.cvtColor(picture, cv2.COLOR_RGB2BGR))
    print("wrote", args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
