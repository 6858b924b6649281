"""Results on every shipped suite: ``agc-vln bench`` per suite, then one docs/results.md.

    python benchmarks/suite_results.py                           # 50 episodes x 2 runs each
    python benchmarks/suite_results.py --episodes 0-9 --runs 1   # a quicker pass
    python benchmarks/suite_results.py --report-only             # the doc from the runs

Suites can be run one invocation each (``--suites S`` with its own ``--episodes`` /
``--runs``); ``--report-only`` then writes the doc from all of them, each section saying
what its runs were.

For each suite S (default: every suite shipped in ``agc_env/data/suites``) it runs, into
``OUT/<commit>/S/`` (``OUT`` default ``runs/suite-results``; ``<commit>`` is the code's
git commit, so a run on new code never resumes one made by older code, and a rerun on the
same code resumes where it stopped):

- ``methods/``: ``agc-vln bench --suite S`` with the bench's default methods (each method's
  SR_UGV / SR_UAV / SR_joint / SPL / NE; AGC-VLN with ``uav.search`` none, the default);
- ``search/``: ``agc-vln ablate search --values spiral --methods agc-vln --suite S``
  (AGC-VLN with the UAV's sweep, as ``agc-vln@search=spiral``);

then writes ``docs/results.md`` with one section per suite (the table, SR_joint by road
distance, failure attribution; the paper's rows beside ``town10hd`` only), the command
that made it and each suite's wall time. Every episode is determined by its seed and
config, which the run directories record.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SEARCH = "spiral"


def commit() -> str:
    """The code's git commit (short), ``+dirty`` when the tree has changes."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=ROOT,
            capture_output=True,
            text=True,
        ).stdout.strip()
    except OSError:
        return "nogit"
    return (head or "nogit") + ("-dirty" if dirty else "")


def agc_vln(*args: str) -> None:
    """Run one ``agc-vln`` command with this checkout's code; raise if it failed."""
    cmd = [sys.executable, "-m", "agc_agents.cli", *args]
    print("$ agc-vln " + " ".join(args), flush=True)
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    done = subprocess.run(cmd, cwd=ROOT, env=env)
    if done.returncode not in (0, 3):  # 3: a batch stopped early or a weak VLM, still recorded
        raise SystemExit(f"agc-vln {args[0]} failed with exit code {done.returncode}")


def run_suite(suite: str, out: Path, args: argparse.Namespace) -> dict:
    """Both batches of one suite; returns its timing (also stored as ``wall.json``)."""
    common = ["--suite", suite, "--runs", str(args.runs), "--no-figures", "--no-progress"]
    common += ["--episodes", args.episodes] if args.episodes else []
    common += ["--workers", str(args.workers)] if args.workers else []
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    methods = ["--methods", args.methods] if args.methods else []
    agc_vln("bench", *common, *methods, "--out", str(out / "methods"))
    agc_vln(
        "ablate",
        "search",
        "--values",
        args.search,
        "--methods",
        "agc-vln",
        *common,
        "--out",
        str(out / "search"),
    )
    timing = {
        "wall_s": time.perf_counter() - t0,
        "load": [round(load0, 1), round(os.getloadavg()[0], 1)],
        "cores": os.cpu_count(),
        "episodes": args.episodes,
        "runs": args.runs,
    }
    (out / "wall.json").write_text(json.dumps(timing) + "\n")
    return timing


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suites", default=None, help="comma-separated (default: every shipped one)")
    ap.add_argument("--episodes", default=None, help='indices, e.g. "0-9" (default: all)')
    ap.add_argument("--runs", type=int, default=2, help="runs per episode (default 2)")
    ap.add_argument("--methods", default=None, help="default: the bench's own methods")
    ap.add_argument("--search", default=SEARCH, help="uav.search sweep(s) of AGC-VLN's 2nd run")
    ap.add_argument("--workers", type=int, default=None, help="parallel episodes (default: cores)")
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "suite-results")
    ap.add_argument("--docs", type=Path, default=ROOT / "docs" / "results.md")
    ap.add_argument("--report-only", action="store_true", help="no new episodes")
    ap.add_argument(
        "--commit", default=None, help="the run folders of this code commit (default: HEAD's)"
    )
    args = ap.parse_args(argv)

    sys.path.insert(0, str(ROOT))
    from agc_agents.bench.records import RunDir
    from agc_agents.cli import publish_suites
    from agc_env.scenario import builtin_suites

    shipped = sorted(builtin_suites(), key=lambda name: (name != "town10hd", name))
    suites = args.suites.split(",") if args.suites else shipped  # the published pairs first
    base = args.out / (args.commit or commit())
    dirs: list[Path] = []
    notes: dict[str, str] = {}
    for suite in suites:
        out = base / suite
        timing = None if args.report_only else run_suite(suite, out, args)
        if timing is None and (out / "wall.json").is_file():
            timing = json.loads((out / "wall.json").read_text())
        said = []
        # What this suite's runs were made with (a suite can be run alone, with its own
        # --episodes / --runs, and the doc made later with --report-only).
        episodes = (timing or {}).get("episodes", args.episodes)
        n_runs = (timing or {}).get("runs", args.runs)
        if episodes or n_runs < 2:
            runs = f"{n_runs} run{'s' * (n_runs != 1)}"
            said.append(
                f"**A quick pass** (episodes {episodes or 'all'}, {runs}), not the full "
                "suite x 2 runs: `python benchmarks/suite_results.py` makes that."
            )
        if timing is not None:
            said.append(
                f"Wall time of its two batches: {timing['wall_s'] / 60:.1f} min on "
                f"{timing['cores']} cores (1-minute load average {timing['load'][0]} before, "
                f"{timing['load'][1]} after; the machine may be shared)."
            )
        notes[suite] = " ".join(said)
        dirs += [d for d in (out / "methods", out / "search") if RunDir(d).records_path.is_file()]
    given = list(argv if argv is not None else sys.argv[1:])
    shown = ["python", "benchmarks/suite_results.py"]
    while given:  # the command that made the runs: without the report's own options
        a = given.pop(0)
        if a in ("--commit", "--docs") and given:
            given.pop(0)
        elif a != "--report-only" and not a.startswith(("--commit=", "--docs=")):
            shown.append(a)
    publish_suites(dirs, args.docs, " ".join(shown), notes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
