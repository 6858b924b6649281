"""Results on every shipped suite: ``agc-vln bench`` per suite, then one docs/results.md.

    python benchmarks/suite_results.py                           # 50 episodes x 2 runs each
    python benchmarks/suite_results.py --episodes 0-9 --runs 1   # a quicker pass
    python benchmarks/suite_results.py --report-only             # the doc from the runs

Suites can be run one invocation each (``--suites S`` with its own ``--episodes`` /
``--runs``); ``--report-only`` then writes the doc from all of them, each section saying
what its runs were.

For each suite S (default: every suite shipped in ``agc_env/data/suites``) it runs, into
``OUT/<commit>/S/`` (``OUT`` default ``runs/suite-results``; ``<commit>`` is the code's
git commit, read once at the start and recorded in ``OUT/<commit>/run.json``, so a run on
new code never resumes one made by older code, and a rerun on the same code resumes where
it stopped; a tree with uncommitted changes is ``<commit>-dirty-<hash of the diff>``):

- ``methods/``: ``agc-vln bench --suite S`` with the bench's default methods (each method's
  SR_UGV / SR_UAV / SR_joint / SPL / NE; AGC-VLN with ``uav.search`` none, the default);
- ``search/``: ``agc-vln ablate search --values spiral --methods agc-vln --suite S``
  (AGC-VLN with the UAV's sweep, as ``agc-vln@search=spiral``);

then writes ``docs/results.md`` with one section per suite (the table, SR_joint by road
distance, failure attribution; the paper's rows beside ``town10hd`` only), the command
that made it and each suite's wall time; what the maintainers wrote between the
:data:`NOTES` markers (how the runs were made) is kept. Every episode is determined by its
seed and config, which the run directories record.

Safety: one run at a time per ``OUT`` (a second one, e.g. in another shell, stops with an
error naming the first: ``OUT/suite_results.lock``; a lock left by a killed run is taken
over), and a run stops before its next batch if the checkout's commit changed under it
(the batches import the checkout's code). ``--report-only`` takes, for each suite, the
newest run folder that holds it (or the one of ``--commit``) and says each suite's commit.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SEARCH = "spiral"
PARTS = ("methods", "search")  # a suite's two batches, one run folder each


def _git(*args: str) -> str:
    return subprocess.run(
        ["git", *args], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout


def commit() -> str:
    """The code's git commit (short); ``-dirty-<hash>`` when tracked files have changes,
    the hash of those changes (a resume needs the same code, not just the same HEAD)."""
    try:
        head = _git("rev-parse", "--short", "HEAD").strip()
        diff = _git("diff", "HEAD", "--binary")
    except (OSError, subprocess.CalledProcessError):
        return "nogit"
    if not diff:
        return head
    return f"{head}-dirty-{hashlib.sha256(diff.encode()).hexdigest()[:8]}"


class RunLocked(RuntimeError):
    """Another run holds the output folder."""


class RunLock:
    """An exclusive claim on an output folder for one run, as a file made with
    ``O_EXCL`` holding the owner's pid, host and command. A lock whose process is gone
    (same host) is stale and taken over."""

    NAME = "suite_results.lock"

    def __init__(self, folder: Path):
        self.path = Path(folder) / self.NAME
        self.owned = False

    def holder(self) -> dict | None:
        """The live holder's record, or None (no lock, or a stale one)."""
        try:
            held = json.loads(self.path.read_text("utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, ValueError):
            held = {}  # being written, or damaged: treat as held
        if held.get("host") == socket.gethostname() and not _alive(int(held.get("pid", 0))):
            return None
        return held

    def __enter__(self) -> RunLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        me = {"pid": os.getpid(), "host": socket.gethostname(), "started": _now()}
        me["command"] = " ".join(sys.argv)
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                held = self.holder()
                if held is not None:
                    raise RunLocked(
                        f"{self.path.parent} is in use by another suite_results run (pid "
                        f"{held.get('pid', '?')} on {held.get('host', '?')}, started "
                        f"{held.get('started', '?')}: {held.get('command', '?')}); wait for "
                        f"it, use another --out, or delete {self.path} if it is gone"
                    ) from None
                self.path.unlink(missing_ok=True)  # stale: its run was killed
                continue
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                json.dump(me, f)
            self.owned = True
            return self
        raise RunLocked(f"could not take {self.path}")

    def __exit__(self, *exc) -> None:
        if self.owned:
            self.path.unlink(missing_ok=True)
            self.owned = False


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def start_run(base: Path, code: str) -> dict:
    """``base/run.json``: the commit the run is made with, written once (a resume of the
    same code keeps it)."""
    path = base / "run.json"
    if path.is_file():
        manifest = json.loads(path.read_text("utf-8"))
    else:
        manifest = {"commit": code, "started": _now()}
        with contextlib.suppress(OSError, subprocess.CalledProcessError):
            manifest["head"] = _git("rev-parse", "HEAD").strip()
        base.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(manifest) + "\n", "utf-8")
    return manifest


def check_code(code: str) -> None:
    """Stop if the checkout is no longer the code the run started with."""
    now = commit()
    if now != code:
        raise SystemExit(
            f"suite_results: the checkout changed during the run (started on {code}, now "
            f"{now}); the next batches would run other code. Its records so far are kept "
            f"under {code}; rerun to start a run of the new code."
        )


def newest_runs(out: Path, suite: str) -> list[Path]:
    """Run folders under ``out`` that hold records of ``suite``, newest first (by their
    ``run.json`` start, else the folder's time)."""

    def started(base: Path) -> str:
        try:
            return json.loads((base / "run.json").read_text("utf-8"))["started"]
        except (OSError, ValueError, KeyError):
            return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(base.stat().st_mtime))

    bases = [b for b in out.iterdir() if b.is_dir()] if out.is_dir() else []
    held = [b for b in bases if any((b / suite / p / "episodes.jsonl").is_file() for p in PARTS)]
    return sorted(held, key=started, reverse=True)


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


def run_suite(suite: str, out: Path, args: argparse.Namespace, code: str) -> dict:
    """Both batches of one suite with the code ``code``; returns its timing (also stored
    as ``wall.json``)."""
    common = ["--suite", suite, "--runs", str(args.runs), "--no-figures", "--no-progress"]
    common += ["--episodes", args.episodes] if args.episodes else []
    common += ["--workers", str(args.workers)] if args.workers else []
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    methods = ["--methods", args.methods] if args.methods else []
    check_code(code)
    agc_vln("bench", *common, *methods, "--out", str(out / "methods"))
    check_code(code)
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
        "--commit",
        default=None,
        help="with --report-only: the runs of this commit's folder (default: each suite's newest)",
    )
    args = ap.parse_args(argv)

    sys.path.insert(0, str(ROOT))
    from agc_env.scenario import builtin_suites

    shipped = sorted(builtin_suites(), key=lambda name: (name != "town10hd", name))
    suites = args.suites.split(",") if args.suites else shipped  # the published pairs first
    if args.commit and not args.report_only:
        ap.error("--commit picks the runs of --report-only; a run is made with HEAD's code")
    lock = RunLock(args.out)
    if args.report_only:
        held = lock.holder()
        if held is not None:
            print(
                f"suite_results: note: a run (pid {held.get('pid')}) is writing {args.out};"
                " the doc shows its records so far",
                file=sys.stderr,
            )
        publish(args, suites, argv, fixed=args.out / args.commit if args.commit else None)
        return 0
    code = commit()
    try:
        with lock:
            base = args.out / code
            start_run(base, code)
            for suite in suites:
                run_suite(suite, base / suite, args, code)
            publish(args, suites, argv, fixed=base)
    except RunLocked as e:
        print(f"suite_results: {e}", file=sys.stderr)
        return 2
    return 0


def publish(args: argparse.Namespace, suites: list[str], argv, fixed: Path | None) -> None:
    """Write ``args.docs`` from the runs of ``suites``: those under ``fixed`` (one run
    folder), else each suite's newest."""
    from agc_agents.bench.records import RunDir
    from agc_agents.cli import publish_suites

    dirs: list[Path] = []
    notes: dict[str, str] = {}
    for suite in suites:
        if fixed is not None:
            base = fixed
        else:
            found = newest_runs(args.out, suite)
            if not found:
                print(f"suite_results: no runs of {suite} under {args.out}", file=sys.stderr)
                continue
            base = found[0]
        out = base / suite
        timing = None
        if (out / "wall.json").is_file():
            timing = json.loads((out / "wall.json").read_text())
        said = [f"Code: commit `{base.name}`."]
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
        dirs += [d for d in (out / p for p in PARTS) if RunDir(d).records_path.is_file()]
    given = list(argv if argv is not None else sys.argv[1:])
    shown = ["python", "benchmarks/suite_results.py"]
    while given:  # the command that made the runs: without the report's own options
        a = given.pop(0)
        if a in ("--commit", "--docs", "--out") and given:
            given.pop(0)
        elif a != "--report-only" and not a.startswith(("--commit=", "--docs=", "--out=")):
            shown.append(a)
    kept = kept_notes(args.docs)
    publish_suites(dirs, args.docs, " ".join(shown), notes)
    if kept:
        text = args.docs.read_text("utf-8")
        at = text.find("\n## ")
        at = len(text) if at < 0 else at + 1
        args.docs.write_text(f"{text[:at]}{kept}\n\n{text[at:]}", "utf-8")


NOTES = ("<!-- runs-notes:start -->", "<!-- runs-notes:end -->")
"""What the maintainers wrote about how the runs were made: kept, markers included, across
every regeneration of the doc, before its first suite."""


def kept_notes(doc: Path) -> str:
    """The block between :data:`NOTES` in ``doc`` (markers included), or ``""``."""
    text = doc.read_text("utf-8") if doc.is_file() else ""
    start, end = text.find(NOTES[0]), text.find(NOTES[1])
    return text[start : end + len(NOTES[1])] if 0 <= start < end else ""


if __name__ == "__main__":
    raise SystemExit(main())
