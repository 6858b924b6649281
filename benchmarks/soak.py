"""Reliability soak tests: the long parts of the reliability suite, results in
docs/reliability.md (one section per part, between its markers).

    python benchmarks/soak.py interrupts          # Ctrl-C of a real bench, 10 times
    python benchmarks/soak.py interrupts --trials 3 --no-write

Each part is a ``<name>_section(args) -> markdown`` function registered in
:data:`SECTIONS`; the fast versions of the same checks are in ``tests/``.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from perf_doc import machine, write_section  # noqa: E402

DOC = Path(__file__).resolve().parents[1] / "docs" / "reliability.md"
HEADER = """# Reliability

Measured by `benchmarks/soak.py` (the long parts of the reliability suite; the fast parts
are tests under `tests/`). Each section names the command that produced it.
"""


# -- interrupts: Ctrl-C of the whole process group of `agc-vln bench` --------------------------


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def interrupt_trial(out: Path, delay_s: float, bound_s: float) -> dict:
    """Start ``agc-vln bench`` (2 worker processes) as its own process group, wait until
    both workers run and ``delay_s`` more, send SIGINT to the group as a terminal's Ctrl-C
    does, and observe."""
    from agc_agents.bench.workers import processes_in_session

    cmd = [sys.executable, "-m", "agc_agents.cli", "bench", "--methods", "agc-vln"]
    cmd += ["--episodes", "0-7", "--runs", "1", "--workers", "2", "--no-figures"]
    cmd += ["--out", str(out)]
    proc = subprocess.Popen(
        cmd,
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # a job started in the background by a script inherits SIGINT ignored; a terminal's
        # foreground job has it at its default, which is what this measures
        preexec_fn=_default_sigint,
    )
    t_start = time.monotonic()
    while len(processes_in_session(proc.pid)) < 3 and proc.poll() is None:
        if time.monotonic() - t_start > 300:
            break
        time.sleep(0.05)  # until both workers run (they load the town, then episodes start)
    workers_after = time.monotonic() - t_start
    time.sleep(delay_s)
    os.killpg(proc.pid, signal.SIGINT)
    t0 = time.monotonic()
    hang = False
    try:
        _, err = proc.communicate(timeout=bound_s)
    except subprocess.TimeoutExpired:
        hang = True
        dump = subprocess.run(["py-spy", "dump", "--pid", str(proc.pid)], capture_output=True)
        print(dump.stdout.decode(errors="replace")[-4000:], file=sys.stderr)
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
    took = time.monotonic() - t0
    time.sleep(1.0)  # let the kernel deliver death signals to orphans
    left = processes_in_session(proc.pid)
    if left:
        os.killpg(proc.pid, signal.SIGKILL)
    path = out / "episodes.jsonl"
    lines = path.read_text().splitlines() if path.exists() else []
    import json

    intact = True
    for line in lines:
        try:
            json.loads(line)
        except ValueError:
            intact = False
    return {
        "workers_after_s": workers_after,
        "delay_s": delay_s,
        "exit_s": took,
        "code": proc.returncode,
        "hang": hang,
        "leftover": len(left),
        "resume_lines": err.count("Resume with:"),
        "tracebacks": err.count("Traceback"),
        "records": len(lines),
        "intact": intact,
    }


def interrupts_section(args: argparse.Namespace) -> str:
    trials = []
    with tempfile.TemporaryDirectory(prefix="soak-interrupts-") as tmp:
        for i in range(args.trials):
            # spread the moment over the workers' start-up and their first episodes
            delay = (i * 7 % 10) * 0.8
            load = os.getloadavg()[0]
            t = interrupt_trial(Path(tmp) / f"t{i}", delay, args.bound)
            t["load"] = load
            trials.append(t)
            print(t, file=sys.stderr)
    exits = sorted(t["exit_s"] for t in trials)
    hangs = sum(t["hang"] for t in trials)
    leftover = sum(t["leftover"] for t in trials)
    rows = [
        "## Ctrl-C of `agc-vln bench` (`python benchmarks/soak.py interrupts`)",
        "",
        f"Machine: {machine()}. Each trial starts `agc-vln bench --methods agc-vln "
        "--episodes 0-7 --runs 1 --workers 2` as its own process group, waits until both "
        "worker processes run and then 0-7 s more (spread over the workers' start-up and "
        "their first episodes), sends SIGINT "
        "to the whole group (what Ctrl-C in a terminal does: the workers get it too), and "
        f"waits up to {args.bound:.0f} s for the exit; then it lists the processes left in "
        "the session. 1-minute load average at each trial's start in the last column.",
        "",
        f"**{len(trials)} trials: {hangs} hangs, {leftover} leftover processes; exit after "
        f"SIGINT median {exits[len(exits) // 2]:.2f} s, max {exits[-1]:.2f} s.**",
        "",
        "| trial | workers up after (s) | SIGINT after that (s) | exit after SIGINT (s) "
        "| exit code | hang | leftover processes | 'Resume with' lines | tracebacks "
        "| records kept | records parse | load |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for i, t in enumerate(trials):
        rows.append(
            f"| {i} | {t['workers_after_s']:.1f} | {t['delay_s']:.1f} | {t['exit_s']:.2f} "
            f"| {t['code']} | "
            f"{'yes' if t['hang'] else 'no'} | {t['leftover']} | {t['resume_lines']} | "
            f"{t['tracebacks']} | {t['records']} | {'yes' if t['intact'] else 'NO'} | "
            f"{t['load']:.1f} |"
        )
    return "\n".join(rows)


SECTIONS: dict[str, Callable[[argparse.Namespace], str]] = {
    "interrupts": interrupts_section,
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("section", choices=sorted(SECTIONS))
    ap.add_argument("--trials", type=int, default=10, help="interrupts: trials (default 10)")
    ap.add_argument("--bound", type=float, default=30.0, help="interrupts: hang after (s)")
    ap.add_argument("--no-write", action="store_true", help="print, do not write the doc")
    args = ap.parse_args(argv)
    body = SECTIONS[args.section](args)
    print(body)
    if not args.no_write:
        if not DOC.is_file():
            DOC.write_text(HEADER, "utf-8")
        write_section(args.section, body, doc=DOC)
        print(f"wrote the {args.section} section of {DOC}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
