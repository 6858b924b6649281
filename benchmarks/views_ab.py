"""Before / after of the Gymnasium views, interleaved in one process.

    python benchmarks/views_ab.py --base main                # steps/s of both, and ratios
    python benchmarks/views_ab.py --base d139b37 --rounds 8 --steps 100 ugv:64:image

On a shared machine two runs minutes apart differ by tens of percent; so the base
commit's ``agc_env`` is exported (``git archive``) under another package name
(``agc_env_base``, its imports rewritten) and both versions' envs step in turns in this
one process, each for ``--steps`` steps per round (which goes first alternates). Steps
per second are per second of processor time. A case is ``view:size:obs_mode``
(``ugv`` = UGVNav-v0, ``uav`` = UAVSearch-v0; ``obs_mode`` image or vector), with the
view's defaults otherwise (``frame_skip`` 1: an image every step).
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import subprocess
import sys
import tarfile
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CASES = ("ugv:64:image", "ugv:84:image", "uav:64:image", "uav:84:image", "ugv:64:vector")


def export_base(ref: str, folder: Path) -> str:
    """The ``agc_env`` of git ``ref`` as package ``agc_env_base`` in ``folder``."""
    archive = folder / "base.tar"
    with archive.open("wb") as f:
        subprocess.run(["git", "archive", ref, "agc_env"], cwd=ROOT, stdout=f, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(folder / "x", filter="data")
    src, dst = folder / "x" / "agc_env", folder / "agc_env_base"
    src.rename(dst)
    word = re.compile(r"\bagc_env\b")
    for path in dst.rglob("*.py"):
        path.write_text(word.sub("agc_env_base", path.read_text()))
    return "agc_env_base"


def make(package: str, case: str, traffic: str | None):
    """The env of ``case`` from ``package``, reset, with its seeded action list."""
    views = importlib.import_module(package + ".gym")
    name, size, mode = case.split(":")
    cls = {"ugv": views.UGVNavEnv, "uav": views.UAVSearchEnv}[name]
    overrides = {"traffic.density": traffic} if traffic else None
    env = cls(obs_mode=mode, image_size=int(size), frame_skip=1, config_overrides=overrides)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(64)]
    for a in actions[:10]:  # warm the caches
        env.step(a)
    return [env, actions, 0]


def run(state, steps: int) -> float:
    """Processor seconds of ``steps`` steps."""
    env, actions = state[0], state[1]
    t0 = time.process_time()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(actions[state[2] % 64])
        state[2] += 1
        if term or trunc:
            env.reset()
    return time.process_time() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="*", default=list(CASES))
    ap.add_argument("--base", default="main", help="git ref to compare with")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--steps", type=int, default=100, help="steps per env per round")
    ap.add_argument("--traffic", default=None, help="traffic.density of both (default: the views)")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore", message="Overriding environment")
    sys.path.insert(0, str(ROOT))
    with tempfile.TemporaryDirectory() as tmp:
        sys.path.insert(0, tmp)
        versions = {"base": export_base(args.base, Path(tmp)), "this": "agc_env"}
        envs = {(v, c): make(p, c, args.traffic) for v, p in versions.items() for c in args.cases}
        total = dict.fromkeys(envs, 0.0)
        load = [os.getloadavg()[0]]
        for r in range(args.rounds):
            for case in args.cases:
                for v in ("base", "this") if r % 2 == 0 else ("this", "base"):
                    total[(v, case)] += run(envs[(v, case)], args.steps)
        load.append(os.getloadavg()[0])
    n = args.rounds * args.steps
    print(f"base {args.base}; 1-minute load average {load[0]:.1f} / {load[1]:.1f}")
    print("| case | base steps/s | this steps/s | this / base |")
    print("|---|---|---|---|")
    for case in args.cases:
        b, t = n / total[("base", case)], n / total[("this", case)]
        print(f"| {case} | {b:,.0f} | {t:,.0f} | {t / b:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
