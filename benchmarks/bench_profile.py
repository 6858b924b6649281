"""Where `agc-vln bench` spends its processor time: py-spy over the bench and its workers.

    python benchmarks/bench_profile.py                      # default bench, episodes 0-9, 1 run
    python benchmarks/bench_profile.py --episodes 0-49 --runs 1 --no-write
    python benchmarks/bench_profile.py --bench-args "--methods agc-vln"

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
    ("physics step (PhysicsWorld.step)", r"^PhysicsWorld\.step \("),
    ("team.act (policies)", r"^Team\.act \(agc_agents/policy"),
    ("offline VLM queries (OfflineVLM.query)", r"^OfflineVLM\.query \("),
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


def run(bench_args: list[str], rate: int) -> tuple[dict, dict]:
    """Run the bench under py-spy; (summary, facts of the run)."""
    out = Path(tempfile.mkdtemp(prefix="bench-profile-"))
    raw = out / "profile.txt"
    cmd = [sys.executable, "-m", "agc_agents.cli", "bench", *bench_args]
    cmd += ["--out", str(out / "run"), "--no-progress", "--no-figures"]
    spy = ["py-spy", "record", "--subprocesses", "--format", "raw", "--nonblocking"]
    spy += ["--rate", str(rate), "--output", str(raw), "--", *cmd]
    load0 = os.getloadavg()[0]
    proc = subprocess.run(spy, capture_output=True, text=True)
    load1 = os.getloadavg()[0]
    if proc.returncode != 0 or not raw.is_file():
        raise RuntimeError(f"{' '.join(spy)} failed:\n{proc.stderr[-3000:]}")
    records = (out / "run" / "episodes.jsonl").read_text().splitlines()
    summary = summarise(parse_raw(raw))
    shutil.rmtree(out, ignore_errors=True)
    return summary, {"episodes": len(records), "load": (load0, load1), "rate": rate}


def render(summary: dict, facts: dict, shown: str) -> str:
    total = max(1, summary["total"])
    rate = facts["rate"]
    lines = [
        "## Where the bench's time goes (`python benchmarks/bench_profile.py`)",
        "",
        f"`{shown}` ({facts['episodes']} episodes) under `py-spy record --subprocesses` "
        f"at {rate} samples/s on {machine()}; 1-minute load average "
        f"{facts['load'][0]:.1f}-{facts['load'][1]:.1f}. {summary['total']} samples, "
        f"about {summary['total'] / rate:.0f} s of processor time (bench process and "
        f"workers), {summary['total'] / rate / max(1, facts['episodes']):.2f} s per "
        "episode. Parts are inclusive and can nest (a camera render is inside env.step).",
        "",
        "| part | samples | share |",
        "|---|---|---|",
    ]
    for label, n in summary["parts"]:
        lines.append(f"| {label} | {n} | {100 * n / total:.1f}% |")
    lines += ["", "Functions with the most samples of their own:", ""]
    lines += ["| function (self) | samples | share |", "|---|---|---|"]
    for func, n in summary["self"]:
        lines.append(f"| `{func}` | {n} | {100 * n / total:.1f}% |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", default="0-9", help="the bench's --episodes (default 0-9)")
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--bench-args", default="", help="more agc-vln bench arguments")
    ap.add_argument("--rate", type=int, default=50, help="py-spy samples per second")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args(argv)
    bench_args = ["--episodes", args.episodes, "--runs", str(args.runs)]
    bench_args += shlex.split(args.bench_args)
    shown = " ".join(["agc-vln bench", *bench_args])
    summary, facts = run(bench_args, args.rate)
    text = render(summary, facts, shown)
    print(text)
    if not args.no_write:
        write_section("bench-profile", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
