"""Where `agc-vln bench` spends its processor time: py-spy over the bench and its workers.

    python benchmarks/bench_profile.py                      # default bench, episodes 0-9, 1 run
    python benchmarks/bench_profile.py --episodes 0-49 --runs 1 --no-write
    python benchmarks/bench_profile.py --bench-args "--methods agc-vln"
    python benchmarks/bench_profile.py --baseline /tmp/main   # that checkout first, then this

Runs the real command (``agc-vln bench ... --no-progress --no-figures`` into a fresh
``--out``) under ``py-spy record --subprocesses --format raw`` and reads the collapsed
stacks: every sample is one thread of one process seen running, so shares are shares of
the processor time of the bench process and its workers together. The table gives the
parts of the benchmark (inclusive: a sample counts for every part on its stack, so parts
can nest) and the functions with the most samples of their own (self). The section
``bench-profile`` of docs/performance.md is rewritten unless ``--no-write``.
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from perf_doc import machine, write_section  # noqa: E402

PARTS: tuple[tuple[str, str], ...] = (
    ("start-up: imports", r"^_find_and_load \("),
    ("start-up: town import + dressing (load_town)", r"^load_town \(agc_env/town/"),
    ("start-up: suite (scenarios dressed)", r"^_cached_suite \(agc_env/scenario"),
    ("start-up: static raster (TownRaster.for_town)", r"^TownRaster\.for_town \("),
    ("env construction (parallel_env)", r"^parallel_env \(agc_env/env"),
    ("physics world built (PhysicsWorld.__init__)", r"^PhysicsWorld\.__init__ \("),
    ("env.step", r"^AirGroundEnv\.step \("),
    ("camera renders (Simulation.render_camera)", r"^Simulation\.render_camera \("),
    ("camera effects: weather, grade, lens (effects.apply)", r"^apply \(agc_env/sensors/eff"),
    ("physics step (PhysicsWorld.step)", r"^PhysicsWorld\.step \("),
    ("traffic (Traffic.step)", r"^Traffic\.step \(agc_env/traffic"),
    ("env bookkeeping: observations and infos", r"^AirGroundEnv\._(observations|info) \("),
    ("team.act (policies)", r"^Team\.act \(agc_agents/policy"),
    ("offline VLM queries (OfflineVLM.query)", r"^OfflineVLM\.query \("),
    ("VLM: camera correction (photometric.estimate)", r"^estimate \(agc_agents/vlm/photo"),
    ("VLM: vehicle finder (find_vehicles)", r"^find_vehicles \(agc_agents/vlm/offline"),
    ("episode outcome and record (_loop after the steps)", r"^(attribute|check_path) \("),
    ("bench parent: writing records, report", r"^(build_report|RunDir\.|_Writer\.)"),
)
"""(label, regex on a frame ``function (file:line)``) of the parts shown."""


def parse_raw(path: Path) -> list[tuple[list[str], int]]:
    """py-spy raw output as (frames root first, without the process frame; count)."""
    out = []
    for line in path.read_text("utf-8", errors="replace").splitlines():
        stack, _, count = line.rpartition(" ")
        if not stack or not count.isdigit():
            continue
        frames = stack.split(";")
        if frames and frames[0].startswith("process "):
            frames = frames[1:]
        out.append((frames, int(count)))
    return out


def _function(frame: str) -> str:
    """``name (file)`` of a ``name (file:line)`` frame."""
    return re.sub(r":\d+\)$", ")", frame)


def summarise(stacks: list[tuple[list[str], int]], top: int = 15) -> dict:
    total = sum(c for _, c in stacks)
    parts = collections.Counter()
    own = collections.Counter()
    inclusive = collections.Counter()
    compiled = [(label, re.compile(rx)) for label, rx in PARTS]
    for frames, count in stacks:
        funcs = [_function(f) for f in frames]
        for label, rx in compiled:
            if any(rx.search(f) for f in funcs):
                parts[label] += count
        if funcs:
            own[funcs[-1]] += count
        for f in set(funcs):
            inclusive[f] += count
    return {
        "total": total,
        "parts": [(label, parts[label]) for label, _ in PARTS],
        "self": own.most_common(top),
        "inclusive": inclusive.most_common(top),
    }


def run(bench_args: list[str], rate: int, tree: Path = ROOT) -> tuple[dict, dict]:
    """Run the bench of checkout ``tree`` under py-spy; (summary, facts of the run)."""
    out = Path(tempfile.mkdtemp(prefix="bench-profile-"))
    raw = out / "profile.txt"
    cmd = [sys.executable, "-m", "agc_agents.cli", "bench", *bench_args]
    cmd += ["--out", str(out / "run"), "--no-progress", "--no-figures"]
    spy = ["py-spy", "record", "--subprocesses", "--format", "raw", "--nonblocking"]
    spy += ["--rate", str(rate), "--output", str(raw), "--", *cmd]
    env = dict(os.environ, PYTHONPATH=str(tree))
    load0 = os.getloadavg()[0]
    proc = subprocess.run(spy, capture_output=True, text=True, cwd=str(tree), env=env)
    load1 = os.getloadavg()[0]
    if proc.returncode != 0 or not raw.is_file():
        raise RuntimeError(f"{' '.join(spy)} failed:\n{proc.stderr[-3000:]}")
    records = (out / "run" / "episodes.jsonl").read_text().splitlines()
    summary = summarise(parse_raw(raw))
    shutil.rmtree(out, ignore_errors=True)
    return summary, {"episodes": len(records), "load": (load0, load1), "rate": rate}


def render(runs: list[tuple[str, dict, dict]], shown: str) -> str:
    """Markdown: the parts of each checkout's profile side by side, then each one's top
    functions by own samples."""
    rate = runs[0][2]["rate"]
    lines = [
        "## Where the bench's time goes (`python benchmarks/bench_profile.py`)",
        "",
        f"`{shown}` under `py-spy record --subprocesses` at {rate} samples/s on "
        f"{machine()}, each checkout in turn. A sample is one thread of the bench process "
        "or of a worker seen running (or ready to run: on a loaded machine that includes "
        "waiting for a core), so the shares, not the totals, are the figures to read. Parts "
        "are inclusive and can nest (a camera render is inside env.step).",
        "",
    ]
    for label, summary, facts in runs:
        per = summary["total"] / rate / max(1, facts["episodes"])
        lines.append(
            f"- {label}: {facts['episodes']} episodes, {summary['total']} samples "
            f"({per:.2f} sampled s per episode), 1-minute load average "
            f"{facts['load'][0]:.1f}-{facts['load'][1]:.1f}"
        )
    head = " | ".join(f"{label}: share (sampled s / episode)" for label, _, _ in runs)
    lines += ["", f"| part | {head} |"]
    lines.append("|---|" + "---|" * len(runs))
    for i, (part, _) in enumerate(PARTS):
        cells = [
            f"{100 * summary['parts'][i][1] / max(1, summary['total']):.1f}% "
            f"({summary['parts'][i][1] / rate / max(1, facts['episodes']):.2f} s)"
            for _, summary, facts in runs
        ]
        lines.append(f"| {part} | " + " | ".join(cells) + " |")
    for label, summary, _ in runs:
        total = max(1, summary["total"])
        lines += ["", f"Functions with the most samples of their own, {label}:", ""]
        lines += ["| function (self) | share |", "|---|---|"]
        for func, n in summary["self"]:
            lines.append(f"| `{func}` | {100 * n / total:.1f}% |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", default="0-9", help="the bench's --episodes (default 0-9)")
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--bench-args", default="", help="more agc-vln bench arguments")
    ap.add_argument("--rate", type=int, default=50, help="py-spy samples per second")
    ap.add_argument("--baseline", type=Path, default=None, help="another checkout, profiled first")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args(argv)
    bench_args = ["--episodes", args.episodes, "--runs", str(args.runs)]
    bench_args += shlex.split(args.bench_args)
    shown = " ".join(["agc-vln bench", *bench_args])
    trees = [("this branch", ROOT)]
    if args.baseline is not None:
        trees.insert(0, (f"baseline ({args.baseline.resolve().name})", args.baseline.resolve()))
    runs = []
    for label, tree in trees:
        summary, facts = run(bench_args, args.rate, tree)
        print(f"{label}: {summary['total']} samples, {facts}", flush=True)
        runs.append((label, summary, facts))
    text = render(runs, shown)
    print(text)
    if not args.no_write:
        write_section("bench-profile", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
