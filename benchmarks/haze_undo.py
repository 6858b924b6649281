"""How close the offline responder's haze correction brings a foggy frame to the clear one.

    python benchmarks/haze_undo.py                 # seeds 9201-9203, 3 tasks each
    python benchmarks/haze_undo.py --seeds 9201 --tasks 2 --fog 0.2

Frames: the drone's first downward view (60 m) of easy tasks drawn by ``make_suite`` on
procedural towns no suite uses, rendered by the env in the ``fixed`` look twice: clear and
with ``appearance.fog``. Each foggy frame is undone by
:func:`agc_agents.vlm.photometric.normalize` with the airlight's colour from the darkest
pixels (the default) and from the brightest ones (``airlight_from_dark=False``); the
error is the mean absolute difference from the clear frame, grey levels. Prints one row
per frame and the medians (markdown).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def clear_and_foggy(scenario, fog: float) -> tuple[np.ndarray, np.ndarray]:
    """The drone's first downward frame of ``scenario`` (the ``fixed`` look, reset seed 0),
    clear and with ``appearance.fog = fog``."""
    from agc_env.env import AirGroundEnv

    frames = []
    for f in (0.0, fog):
        env = AirGroundEnv(
            scenario=scenario, config_overrides={"appearance": "fixed", "appearance.fog": f}
        )
        obs, _ = env.reset(seed=0)
        env.close()
        frames.append(obs["uav"]["image"])
    return frames[0], frames[1]


def rows(seeds: list[int], tasks: int, fog: float) -> list[tuple[str, float, float, float]]:
    """``(frame, error uncorrected, from the darkest pixels, from the brightest)``."""
    import agc_env
    from agc_agents.vlm.photometric import PhotometricConfig, normalize
    from agc_env.scenario import make_suite

    configs = (PhotometricConfig(), PhotometricConfig(airlight_from_dark=False))
    out = []
    for seed in seeds:
        town = agc_env.load_town(f"procedural:{seed}")
        for k, scenario in enumerate(make_suite(town, n=tasks, seed=seed, difficulty="easy")):
            clear, foggy = clear_and_foggy(scenario, fog)
            clear = clear.astype(np.float32)
            errors = [
                float(np.abs(img.astype(np.float32) - clear).mean())
                for img in (foggy, *(normalize(foggy, c)[0] for c in configs))
            ]
            out.append((f"procedural:{seed} task {k}", *errors))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="9201,9202,9203", help="procedural town seeds")
    ap.add_argument("--tasks", type=int, default=3, help="easy tasks per town")
    ap.add_argument("--fog", type=float, default=0.35, help="appearance.fog of the foggy frame")
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    table = rows(seeds, args.tasks, args.fog)
    print(f"fog {args.fog}; load average {', '.join(f'{x:.1f}' for x in os.getloadavg())}\n")
    print("| frame | uncorrected | airlight from the darkest | from the brightest |")
    print("|---|---|---|---|")
    for name, raw, dark, bright in table:
        print(f"| {name} | {raw:.1f} | {dark:.1f} | {bright:.1f} |")
    med = np.median(np.array([r[1:] for r in table]), axis=0)
    closer = sum(d < b for _, _, d, b in table)
    print(f"| median | {med[0]:.1f} | {med[1]:.1f} | {med[2]:.1f} |")
    print(f"\nfrom the darkest closer to the clear frame in {closer} of {len(table)} frames")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
