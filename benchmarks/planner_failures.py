"""Where AGC-VLN fails with each offline planner, beside the paper's breakdown.

    python benchmarks/planner_failures.py                 # runs both, writes docs/vlm.md
    python benchmarks/planner_failures.py --runs-from patch=DIR [exact=DIR]  # existing runs

It runs ``agc-vln bench --methods agc-vln --runs 1`` twice (``vlm.planner=exact``, the
default, and ``vlm.planner=patch``) on the published suite and reads each run's failure
attribution (``agc_agents.bench.attribution``: global localisation, path planning, local
execution; the first stage to deviate from ground truth). The paper's shares (61 / 22 /
17 %) are printed beside them for reference, never used to set the planner.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from perf_doc import machine, write_section  # noqa: E402

from agc_agents.bench.attribution import STAGES, attribution_table  # noqa: E402
from agc_agents.bench.metrics import joint_success  # noqa: E402
from agc_agents.bench.records import latest, read_records  # noqa: E402

DOC = Path(__file__).resolve().parents[1] / "docs" / "vlm.md"
PAPER = {"path_planning": 0.61, "local_execution": 0.22, "global_localisation": 0.17}
"""The paper's attribution of AGC-VLN's failures (for comparison only)."""


def run_bench(out: Path, planner: str, episodes: str | None, workers: int) -> None:
    cmd = [sys.executable, "-m", "agc_agents.cli", "bench", "--methods", "agc-vln"]
    cmd += ["--runs", "1", "--out", str(out), "--no-progress", "--no-figures"]
    cmd += ["--workers", str(workers), "--set", f"vlm.planner={planner}"]
    if episodes:
        cmd += ["--episodes", episodes]
    subprocess.run(cmd, check=True)


def breakdown(run_dir: Path) -> dict:
    records = latest(read_records(run_dir / "episodes.jsonl"))
    table = attribution_table(records).get("agc-vln", {"failed": 0, "stages": {}})
    ok = [r for r in records if r.ok]
    return {
        "episodes": len(ok),
        "success": sum(bool(joint_success(r)) for r in ok),
        "failed": table["failed"],
        "stages": {s: table["stages"].get(s, 0) for s in STAGES},
    }


def section(rows: dict[str, dict], note: str) -> str:
    head = "| planner | episodes | joint successes | failures |" + "".join(
        f" {s.replace('_', ' ')} |" for s in PAPER
    )
    lines = [head, "|" + "---|" * (4 + len(PAPER))]
    for name, b in rows.items():
        n = b["failed"]
        cells = [name, str(b["episodes"]), str(b["success"]), str(n)]
        cells += [
            f"{b['stages'][s]} ({100 * b['stages'][s] / n:.0f} %)" if n else "—" for s in PAPER
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append(
        "| paper (AGC-VLN, CARLA) | | | | "
        + " | ".join(f"{100 * v:.0f} %" for v in PAPER.values())
        + " |"
    )
    return "\n".join(
        [
            "### Failure breakdown per planner",
            "",
            "`python benchmarks/planner_failures.py`: `agc-vln bench --methods agc-vln "
            "--runs 1` on the published Town10HD episodes, once per `vlm.planner`; the "
            "failures attributed to the first stage that deviated from ground truth "
            "(docs/metrics.md). The paper's shares are its own run, for reference.",
            "",
            *lines,
            "",
            note,
        ]
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", default=None, help='indices, e.g. "0-9" (default: all)')
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--runs-from", nargs="+", metavar="PLANNER=DIR", default=None, help="existing runs"
    )
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    if args.runs_from:
        dirs = {k: Path(v) for k, _, v in (item.partition("=") for item in args.runs_from)}
    else:
        tmp = Path(tempfile.mkdtemp(prefix="planner-failures-"))
        dirs = {p: tmp / p for p in ("exact", "patch")}
        for p, d in dirs.items():
            run_bench(d, p, args.episodes, args.workers)
    rows = {p: breakdown(d) for p, d in dirs.items()}
    note = (
        f"({time.perf_counter() - t0:.0f} s on {machine()}, load average {load:.1f} at the start)"
        if not args.runs_from
        else f"(from the runs in {', '.join(str(d) for d in dirs.values())}, on {machine()})"
    )
    body = section(rows, note)
    print(body)
    if not args.no_write:
        write_section("planner-failures", body, DOC)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
