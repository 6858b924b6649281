"""Where AGC-VLN fails with each offline planner, beside the paper's breakdown.

    python benchmarks/planner_failures.py            # exact, patch:28, patch:32; docs/vlm.md
    python benchmarks/planner_failures.py --planners patch:48 --episodes 0-9 --no-write
    python benchmarks/planner_failures.py --report-only --out DIR   # the table of earlier runs

Per planner (``exact``: ``vlm.planner=exact``, the default; ``patch:N``:
``vlm.planner=patch`` with ``vlm.patch_px=N``) it runs ``agc-vln bench --methods agc-vln
--runs 1`` on the published suite with the bench's defaults otherwise (``appearance=varied``,
moderate traffic, sampled latency), under ``nice``, one run after the other, into
``DIR/<planner>`` (default ``DIR``: ``runs/planner-failures/<commit>``). A finished run
keeps its wall time, CPU time and load averages in ``run.json`` and is not run again; an
interrupted one resumes (the bench skips finished episodes; the table then says that its
times cover only the episodes of the resuming invocation).

It reads each run's failure attribution (``agc_agents.bench.attribution``: global
localisation, path planning, local execution), and counts, over all episodes, the accepted
paths that the attribution's ground-truth check calls undrivable (the planner's errors that
the car survived included). The paper's shares (61 / 22 / 17 %) are printed beside them for
reference, never used to set the planner.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shlex
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from perf_doc import machine, write_section  # noqa: E402
from suite_results import commit  # noqa: E402

from agc_agents.bench.attribution import STAGES, attribution_table  # noqa: E402
from agc_agents.bench.metrics import joint_success  # noqa: E402
from agc_agents.bench.records import latest, read_records  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "vlm.md"
PLANNERS = ("exact", "patch:28", "patch:32")
PAPER = {"path_planning": 0.61, "local_execution": 0.22, "global_localisation": 0.17}
"""The paper's attribution of AGC-VLN's failures (for comparison only)."""


def planner_options(planner: str) -> list[str]:
    """The ``--set`` options of a planner name (``exact`` or ``patch:N``)."""
    kind, _, px = planner.partition(":")
    if kind == "exact" and not px:
        return ["vlm.planner=exact"]
    if kind == "patch" and px.isdigit():
        return ["vlm.planner=patch", f"vlm.patch_px={int(px)}"]
    raise ValueError(f"planner must be 'exact' or 'patch:N', got {planner!r}")


def bench_command(out: Path, planner: str, episodes: str | None, workers: int) -> list[str]:
    """The ``agc-vln bench`` arguments of one planner's run."""
    cmd = ["bench", "--methods", "agc-vln", "--runs", "1", "--workers", str(workers)]
    for opt in planner_options(planner):
        cmd += ["--set", opt]
    if episodes:
        cmd += ["--episodes", episodes]
    return cmd + ["--out", str(out), "--no-progress", "--no-figures"]


def _ok_episodes(out: Path) -> int:
    path = out / "episodes.jsonl"
    return sum(r.ok for r in latest(read_records(path))) if path.is_file() else 0


def run_bench(out: Path, planner: str, episodes: str | None, workers: int, nice: int) -> dict:
    """Run (or resume) one planner's bench; its timing, also kept in ``out/run.json``."""
    args = bench_command(out, planner, episodes, workers)
    cmd = ["nice", "-n", str(nice), sys.executable, "-m", "agc_agents.cli", *args]
    before = _ok_episodes(out)
    load0 = os.getloadavg()[0]
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    timing = {
        "command": "agc-vln " + shlex.join(args),
        "commit": commit(),
        "wall_s": wall,
        "cpu_s": (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime),
        "load_start": load0,
        "load_end": os.getloadavg()[0],
        "episodes_run": _ok_episodes(out) - before,
        "episodes_before": before,
        "finished": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }
    (out / "run.json").write_text(json.dumps(timing, indent=1))
    return timing


def breakdown(run_dir: Path) -> dict:
    """Episodes, successes, the attribution and the undrivable accepted paths of a run."""
    records = [r for r in latest(read_records(run_dir / "episodes.jsonl")) if r.ok]
    table = attribution_table(records).get("agc-vln", {"failed": 0, "stages": {}, "details": {}})
    accepted = [p for r in records for p in r.planned_paths if p.get("accepted") and p.get("check")]
    timing = run_dir / "run.json"
    return {
        "episodes": len(records),
        "success": sum(bool(joint_success(r)) for r in records),
        "failed": table["failed"],
        "stages": {s: table["stages"].get(s, 0) for s in STAGES},
        "details": dict(sorted(table["details"].items())),
        "paths": len(accepted),
        "undrivable": sum(not p["check"]["valid"] for p in accepted),
        "through_building": sum(p["check"].get("buildings", 0) > 0 for p in accepted),
        "timing": json.loads(timing.read_text()) if timing.is_file() else None,
    }


def _share(k: int, n: int) -> str:
    return f"{k} ({100 * k / n:.0f} %)" if n else "—"


def section(rows: dict[str, dict]) -> str:
    """The docs/vlm.md section: the table, then how each run was made."""
    head = ["planner", "episodes", "joint successes", "failures"]
    head += [s.replace("_", " ") for s in PAPER]
    head += ["failure details", "accepted paths undrivable / through a building (all episodes)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, b in rows.items():
        n = b["failed"]
        cells = [f"`{name}`", str(b["episodes"]), str(b["success"]), str(n)]
        cells += [_share(b["stages"][s], n) for s in PAPER]
        cells.append(", ".join(f"{k.split('/')[1]}: {v}" for k, v in b["details"].items()) or "—")
        cells.append(f"{b['undrivable']} / {b['through_building']} of {b['paths']}")
        lines.append("| " + " | ".join(cells) + " |")
    paper = [f"{100 * v:.0f} %" for v in PAPER.values()]
    lines.append("| paper (AGC-VLN, CARLA) | | | | " + " | ".join(paper) + " | | |")
    how = []
    for name, b in rows.items():
        t = b["timing"]
        if t is None:
            how.append(f"- `{name}`: from an existing run (no timing kept).")
            continue
        resumed = ""
        if t.get("episodes_before"):
            resumed = (
                f" for the {t['episodes_run']} episodes it ran (it resumed a run stopped "
                f"after {t['episodes_before']}; their time is not in these figures)"
            )
        how.append(
            f"- `{name}`: `nice -n 10 {t['command']}` at commit {t['commit']}, finished "
            f"{t['finished']}: wall {t['wall_s'] / 60:.1f} min, CPU {t['cpu_s'] / 60:.1f} min"
            f"{resumed}, 1-minute load average {t['load_start']:.1f} at the start, "
            f"{t['load_end']:.1f} at the end (other jobs share the 2 cores)."
        )
    return "\n".join(
        [
            "### Failure breakdown per planner",
            "",
            "`python benchmarks/planner_failures.py`: `agc-vln bench --methods agc-vln "
            "--runs 1` on the 50 published Town10HD episodes with the bench's defaults "
            "(`appearance=varied`, moderate traffic, sampled latency, oracle GOAL as "
            "released), once per planner; each jointly failed episode attributed to the "
            "first stage that deviated from ground truth (docs/metrics.md). The last column "
            "counts every accepted path, of successful episodes too, that the attribution's "
            "check calls undrivable (a building or trunk crossed, off the map, or more than "
            "25 % off the driving lanes). The paper's shares are its own run, for reference "
            f"only. On {machine()}:",
            "",
            *lines,
            "",
            *how,
        ]
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--planners", default=",".join(PLANNERS), help="exact and/or patch:N")
    ap.add_argument("--episodes", default=None, help='indices, e.g. "0-9" (default: all)')
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--nice", type=int, default=10)
    ap.add_argument("--out", default=None, help="default: runs/planner-failures/<commit>")
    ap.add_argument("--report-only", action="store_true", help="only read the runs in --out")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    for p in planners:
        planner_options(p)  # a bad name fails before any run
    out = Path(args.out) if args.out else ROOT / "runs" / "planner-failures" / commit()
    rows = {}
    for p in planners:
        run_dir = out / p.replace(":", "-")
        if not args.report_only and not (run_dir / "run.json").is_file():
            run_bench(run_dir, p, args.episodes, args.workers, args.nice)
        if (run_dir / "episodes.jsonl").is_file():
            rows[p] = breakdown(run_dir)
        else:
            print(f"planner_failures: no run of {p} in {run_dir}", file=sys.stderr)
    body = section(rows)
    print(body)
    if not args.no_write and rows:
        write_section("planner-failures", body, DOC)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
