"""The offline responder's photometric references, measured on held-out frames.

    python benchmarks/vlm_calibrate.py            # prints, and writes docs/vlm.md's section
    python benchmarks/vlm_calibrate.py --towns 3 --per-town 4 --no-write

:class:`agc_agents.vlm.photometric.PhotometricConfig` compares what its white-balance
estimators read in a frame (the grey pixels, the white patch) with what they read on the
look the colour rules are written for: the env's ``fixed`` appearance, whose sunlight is
warm. Those reference readings are measured here, never on the frames that score the
responder: the frames are the drone's first downward views (60 m over the UGV, the
env's own render) of easy tasks drawn by ``make_suite`` on *procedural* towns whose seeds
(:data:`SEEDS`) no suite, test or benchmark uses, under the ``fixed`` look. The
robustness table (``benchmarks/vlm_robustness.py``) scores the published ``town10hd``
and ``town01-easy`` start frames, which are not among them.

Reported per reading: the median over the frames (the config's value) and the
interquartile range; also, for comparison only, the exposure and black-level readings
the config's other constants stand for.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from perf_doc import machine, write_section  # noqa: E402

DOC = Path(__file__).resolve().parents[1] / "docs" / "vlm.md"
SEEDS = (9101, 9102, 9103, 9104, 9105, 9106)
"""Procedural town seeds of the calibration frames (used nowhere else)."""


def frames(towns: int, per_town: int) -> list[tuple[str, np.ndarray]]:
    """``(label, image)``: the first downward frame of ``per_town`` easy tasks on each
    of the first ``towns`` calibration towns, ``fixed`` look, reset seed 0."""
    import agc_env
    from agc_env.env import AirGroundEnv
    from agc_env.scenario import make_suite

    out = []
    for seed in SEEDS[:towns]:
        town = agc_env.load_town(f"procedural:{seed}")
        for k, scenario in enumerate(make_suite(town, n=per_town, seed=seed, difficulty="easy")):
            env = AirGroundEnv(scenario=scenario, config_overrides={"appearance": "fixed"})
            obs, _ = env.reset(seed=0)
            out.append((f"procedural:{seed} task {k}", obs["uav"]["image"].copy()))
            env.close()
    return out


def readings(images: list[np.ndarray]) -> dict[str, np.ndarray]:
    """Per frame, the raw readings the config's references stand for."""
    from agc_agents.vlm.asphalt import estimate_asphalt
    from agc_agents.vlm.photometric import _LUMA, read

    rows: dict[str, list] = {
        "grey": [],
        "white": [],
        "key": [],
        "asphalt": [],
        "asphalt_chroma": [],
        "dark": [],
    }
    for img in images:
        r = read(img)
        rows["grey"].append(r.grey_gains)
        rows["white"].append(r.white_gains)
        rows["dark"].append(r.dark_level)
        small = np.clip(r.small, 0, 255)
        rows["key"].append(float(np.percentile(small @ _LUMA, 98)))
        road = estimate_asphalt(small.astype(np.uint8))
        rows["asphalt"].append(road.value if road.found else np.nan)
        rows["asphalt_chroma"].append((road.r, road.b) if road.found else (np.nan, np.nan))
    return {k: np.asarray(v, float) for k, v in rows.items()}


def _fmt(values: np.ndarray, names: str = "R, G, B", digits: int = 2) -> str:
    values = values[np.isfinite(values).all(axis=-1) if values.ndim > 1 else np.isfinite(values)]
    med = np.median(values, axis=0)
    q1, q3 = np.percentile(values, [25, 75], axis=0)
    if values.ndim == 1:
        return f"{med:.1f} (IQR {q1:.1f}-{q3:.1f}; {len(values)} frames)"
    m = ", ".join(f"{v:.{digits}f}" for v in med)
    iqr = "; ".join(f"{a:.{digits}f}-{b:.{digits}f}" for a, b in zip(q1, q3))
    return f"({m}) (IQR {names}: {iqr}; {len(values)} frames)"


def section(rows: dict[str, np.ndarray], n_frames: int, towns: int, per_town: int) -> str:
    from agc_agents.vlm.photometric import PhotometricConfig

    c = PhotometricConfig()
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    lines = [
        "## Photometric references (`python benchmarks/vlm_calibrate.py`)",
        "",
        f"Machine: {machine()}; load average {load}. {n_frames} frames: the drone's first"
        f" downward view of {per_town} easy tasks on each of {towns} procedural towns"
        f" (seeds {', '.join(map(str, SEEDS[:towns]))}, used nowhere else), `fixed` look,"
        " reset seed 0. None of them is a frame the robustness table scores.",
        "",
        "| reading | median over the calibration frames | the config's value |",
        "|---|---|---|",
        f"| grey-pixel gains (`reference_grey`) | {_fmt(rows['grey'])} | {c.reference_grey} |",
        f"| white-patch gains (`reference_white`) | {_fmt(rows['white'])} | {c.reference_white} |",
        f"| 98th percentile luminance (`key`) | {_fmt(rows['key'])} | {c.key} |",
        f"| sunlit asphalt brightness (`asphalt_key`) | {_fmt(rows['asphalt'])} |"
        f" {c.asphalt_key} |",
        f"| sunlit asphalt chromaticity r, b (`reference_asphalt`) |"
        f" {_fmt(rows['asphalt_chroma'], 'r, b', 4)} | {c.reference_asphalt} |",
        f"| dark channel, 0.5th percentile (`black_level`) | {_fmt(rows['dark'])} |"
        f" {c.black_level} |",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--towns", type=int, default=len(SEEDS), help=f"at most {len(SEEDS)}")
    ap.add_argument("--per-town", type=int, default=8)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    if not 1 <= args.towns <= len(SEEDS) or args.per_town < 1:
        ap.error(f"--towns must be 1-{len(SEEDS)} and --per-town at least 1")
    shots = frames(args.towns, args.per_town)
    body = section(readings([img for _, img in shots]), len(shots), args.towns, args.per_town)
    print(body)
    if not args.no_write:
        write_section("vlm-calibrate", body, DOC)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
