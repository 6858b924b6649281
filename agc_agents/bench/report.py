"""Summaries of a run directory: ``summary.md``, ``summary.csv``, ``summary.json``,
``details.json`` and figures, rebuilt from the episode records alone.

``summary.json`` maps each method label to exactly
:data:`~agc_agents.bench.metrics.SUMMARY_KEYS`
(rates as fractions, means for the mean +- std columns, ``null`` where not applicable);
``details.json`` adds standard deviations, counts, per-agent SPL, errors, the failure
attribution and the published rows. ``summary.md`` shows our row of each method beside
the paper's row, labelled ``published (paper)``, for runs on the ``town10hd`` suite (the
published pairs) only.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agc_agents.bench import published
from agc_agents.bench.attribution import STAGES, attribution_table
from agc_agents.bench.basis import row_basis
from agc_agents.bench.metrics import MethodSummary, Stat, identical_levels, summarize
from agc_agents.bench.records import EpisodeRecord, RunDir, jsonable

TABLE_COLUMNS = (
    ("SR_UGV", "SR_UGV"),
    ("SR_UAV", "SR_UAV"),
    ("SR_joint", "SR_joint"),
    ("SPL", "SPL"),
    ("NE", "NE (m)"),
    ("CG", "CG"),
    ("time", "Time (s)"),
    ("vlm_calls", "VLM calls"),
    ("path_uav", "Path_UAV (m)"),
    ("path_ugv", "Path_UGV (m)"),
)
RATE_COLUMNS = {"SR_UGV", "SR_UAV", "SR_joint", "SPL", "CG"}
DASH = "—"


def _fmt_rate(v: float | None, signed: bool = False) -> str:
    if v is None:
        return DASH
    s = f"{100 * v:+.1f}%" if signed and v > 0 else f"{100 * v:.1f}%"
    return s


def _fmt_stat(v: Any) -> str:
    if v is None:
        return DASH
    if isinstance(v, Stat):
        if v.mean is None:
            return DASH
        return f"{v.mean:.1f}" if v.std is None else f"{v.mean:.1f}±{v.std:.1f}"
    if isinstance(v, (tuple, list)):
        return f"{v[0]:.1f}±{v[1]:.1f}"
    return f"{float(v):.1f}"


def format_cell(column: str, value: Any) -> str:
    """One table cell: rates in percent (CG signed), mean±std, ``—`` where not applicable."""
    if column in RATE_COLUMNS:
        return _fmt_rate(value, signed=column == "CG")
    return _fmt_stat(value)


def runs_cell(s: MethodSummary) -> str:
    """``runs (distinct episodes)``, and how many runs repeat an earlier run exactly."""
    text = f"{s.episodes} ({s.distinct_episodes})"
    if s.identical_runs:
        text += f" ⚠ {len(s.identical_runs)} identical"
    return text


def markdown_table(
    summaries: dict[str, MethodSummary],
    with_published: bool = True,
    bases: dict[str, str] | None = None,
) -> str:
    """The results table, each method followed by its published row where there is one;
    ``bases`` (method -> note) fill the last column, what each row rests on."""
    bases = bases or {}
    head = ["Method", "Runs (episodes)"] + [label for _, label in TABLE_COLUMNS] + ["Rests on"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, s in summaries.items():
        cells = [name, runs_cell(s)] + [format_cell(k, getattr(s, k)) for k, _ in TABLE_COLUMNS]
        cells.append(bases.get(name) or DASH)
        lines.append("| " + " | ".join(cells) + " |")
        pub = published.published_row(s.team) if with_published and not s.variant else None
        if pub is not None:
            label = f"{published.PAPER_NAMES.get(s.team, s.team)}, {published.LABEL}"
            cells = [label, f"{published.EPISODES} ({published.EPISODES // 2})"] + [
                format_cell(k, pub[k]) for k, _ in TABLE_COLUMNS
            ]
            cells.append(published.BASIS)
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


ROAD_BINS = (0.0, 80.0, 150.0, 300.0, float("inf"))
"""Road-distance bins (m) of the UGV's start to the goal, for success by distance."""


def distance_bins_markdown(records: Sequence[EpisodeRecord]) -> str:
    """SR_joint per method and road-distance bin (the UGV's shortest drivable path)."""
    from agc_agents.bench.metrics import joint_success

    names = [
        f"{int(a)}-{int(b)} m" if b != float("inf") else f"{int(a)}+ m"
        for a, b in zip(ROAD_BINS, ROAD_BINS[1:], strict=False)
    ]
    counts: dict[str, list[list[int]]] = {}
    for r in records:
        ugv = r.agents.get("ugv")
        ref = ugv.shortest_path if ugv is not None else None
        if not r.ok or ref is None:
            continue
        k = next(i for i, b in enumerate(ROAD_BINS[1:]) if ref < b)
        row = counts.setdefault(r.method, [[0, 0] for _ in names])
        row[k][0] += int(joint_success(r))
        row[k][1] += 1
    lines = ["| Method | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for method, row in counts.items():
        cells = [f"{100 * s / n:.0f}% ({s}/{n})" if n else DASH for s, n in row]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def row_bases(records: Sequence[EpisodeRecord]) -> dict[str, str]:
    """What each method's row rests on (:func:`agc_agents.bench.basis.row_basis` of its
    first ok record)."""
    out: dict[str, str] = {}
    for r in records:
        if r.ok and r.method not in out:
            out[r.method] = row_basis(r)
    return out


def identical_runs_markdown(summaries: dict[str, MethodSummary]) -> list[str]:
    """Lines flagging runs that repeat an earlier run of their episode exactly."""
    flagged = {m: s.identical_runs for m, s in summaries.items() if s.identical_runs}
    if not flagged:
        return []
    lines = [
        "",
        "**Identical runs.** These runs repeat an earlier run of the same episode exactly "
        "(same trajectories, VLM use and logs): they are one draw, counted once in the "
        "standard deviations.",
        "",
    ]
    for m, runs in flagged.items():
        shown = ", ".join(f"ep {x['episode']} run {x['run']}" for x in runs[:12])
        more = f" and {len(runs) - 12} more" if len(runs) > 12 else ""
        lines.append(f"- {m}: {len(runs)} ({shown}{more})")
    return lines


def attribution_markdown(table: dict[str, dict[str, Any]]) -> str:
    head = ["Method", "Jointly failed"] + [s.replace("_", " ") for s in STAGES] + ["Details"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for method, row in table.items():
        n = row["failed"]
        cells = [method, str(n)]
        for s in STAGES:
            c = row["stages"][s]
            cells.append(f"{c} ({100 * c / n:.0f}%)" if n else "0")
        details = ", ".join(f"{k.split('/', 1)[1]}: {v}" for k, v in sorted(row["details"].items()))
        cells.append(details or DASH)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _csv_rows(
    summaries: dict[str, MethodSummary], with_published: bool = True
) -> list[dict[str, Any]]:
    rows = []
    for name, s in summaries.items():
        row: dict[str, Any] = {"method": name, "source": "ours", "episodes": s.episodes}
        for k, _ in TABLE_COLUMNS:
            v = getattr(s, k)
            if isinstance(v, Stat):
                row[k], row[f"{k}_std"] = v.mean, v.std
            else:
                row[k], row[f"{k}_std"] = v, None
        rows.append(row)
        pub = published.published_row(s.team) if with_published and not s.variant else None
        if pub is not None:
            prow: dict[str, Any] = {
                "method": name,
                "source": published.LABEL,
                "episodes": published.EPISODES,
            }
            for k, _ in TABLE_COLUMNS:
                v = pub[k]
                if isinstance(v, tuple):
                    prow[k], prow[f"{k}_std"] = v
                else:
                    prow[k], prow[f"{k}_std"] = v, None
            rows.append(prow)
    return rows


def identical_levels_markdown(records: Sequence[EpisodeRecord]) -> list[str]:
    """Lines flagging ablation levels that repeat another level's runs exactly
    (:func:`~agc_agents.bench.metrics.identical_levels`)."""
    flagged = identical_levels(records)
    if not flagged:
        return []
    lines = [
        "",
        "**Identical levels.** Every run of these levels repeats the same run of another "
        "level exactly (trajectories, VLM use and logs): the level changed nothing the team "
        "did, so its row is not a second measurement.",
        "",
    ]
    for x in flagged:
        lines.append(
            f"- {x['team']}, {x['axis']}: `{x['level']}` = `{x['same_as']}` (all {x['runs']} runs)"
        )
    return lines


def ablation_groups(
    summaries: dict[str, MethodSummary],
) -> dict[str, dict[str, list[MethodSummary]]]:
    """Variant rows grouped by ablation axis, then by team, in order of appearance."""
    out: dict[str, dict[str, list[MethodSummary]]] = {}
    for s in summaries.values():
        axis = s.variant.get("axis")
        if axis:
            out.setdefault(axis, {}).setdefault(s.team, []).append(s)
    return out


COLLISION_ORDER = ("traffic", "pedestrian", "vehicle", "target", "building", "tree", "border")
"""Collision kinds in the report's column order (others follow, sorted): a moving car,
a pedestrian, a parked vehicle, the target truck, static obstacles."""


def collisions_markdown(summaries: dict[str, MethodSummary]) -> list[str]:
    """A table of each method's contact events per episode by kind, one row per agent."""
    seen = {k for s in summaries.values() for kinds in s.collisions_by_kind.values() for k in kinds}
    kinds = [k for k in COLLISION_ORDER if k in seen] + sorted(seen - set(COLLISION_ORDER))
    if not kinds:
        return ["No collisions recorded."]
    out = [
        "| Method | agent | " + " | ".join(kinds) + " |",
        "|---|---|" + "---|" * len(kinds),
    ]
    for m, s in summaries.items():
        for agent, by_kind in s.collisions_by_kind.items():
            cells = " | ".join(f"{by_kind.get(k, 0.0):.2f}" for k in kinds)
            out.append(f"| {m} | {agent.upper()} | {cells} |")
    return out


def by_method_markdown(teams: dict[str, list[MethodSummary]]) -> list[str]:
    """SR_joint of each method (columns) at each level of one axis (rows)."""
    levels: list[Any] = []
    for rows in teams.values():
        levels += [s.variant.get("value") for s in rows if s.variant.get("value") not in levels]
    at = {(t, s.variant.get("value")): s for t, rows in teams.items() for s in rows}
    out = ["| value | " + " | ".join(teams) + " |", "|---|" + "---|" * len(teams)]
    for v in levels:
        cells = [_fmt_rate(at[(t, v)].SR_joint) if (t, v) in at else "—" for t in teams]
        out.append(f"| {v} | " + " | ".join(cells) + " |")
    return out


@dataclass
class Report:
    """What :func:`build_report` wrote.

    ``vlm`` is :func:`vlm_health` of the records; ``notes`` are messages for the user
    (figures skipped, most VLM calls failed); ``stopped`` is set by
    :func:`~agc_agents.bench.batch.run_benchmark` when the batch was stopped early.
    """

    summaries: dict[str, MethodSummary]
    attribution: dict[str, dict[str, Any]]
    table: str
    files: list[Path] = field(default_factory=list)
    errors: list[EpisodeRecord] = field(default_factory=list)
    vlm: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    stopped: str | None = None

    @property
    def vlm_mostly_failed(self) -> bool:
        """Whether more than half of the run's VLM calls failed."""
        return bool(self.vlm.get("calls")) and 2 * self.vlm["failed"] > self.vlm["calls"]


def vlm_health(records: Sequence[EpisodeRecord]) -> dict[str, Any]:
    """VLM calls of the controlled agents over all records that have them (including
    ``vlm_unavailable`` error records): ``calls``, ``failed``, ``failures`` by kind and
    ``transport`` (calls that got no answer, :func:`~agc_agents.bench.remote.is_transport_kind`)."""
    from agc_agents.bench.remote import is_transport_kind

    calls = failed = 0
    kinds: dict[str, int] = {}
    for r in records:
        for a in r.active_agents():
            v = r.agents[a].vlm or {}
            n = int(v.get("calls") or 0)
            calls += n
            failed += int(v.get("failed", n - int(v.get("ok") or 0)) or 0)
            for k, c in (v.get("failures") or {}).items():
                kinds[k] = kinds.get(k, 0) + int(c)
    transport = sum(c for k, c in kinds.items() if is_transport_kind(k))
    return {
        "calls": calls,
        "failed": failed,
        "failures": dict(sorted(kinds.items(), key=lambda kv: -kv[1])),
        "transport": transport,
    }


def vlm_note(health: dict[str, Any]) -> str | None:
    """A warning when most VLM calls failed, saying whether the model was unreachable or
    answered unusably (so the numbers are not read as the method's)."""
    calls, failed = health.get("calls", 0), health.get("failed", 0)
    if not calls or 2 * failed <= calls:
        return None
    kinds = ", ".join(f"{k} {c}" for k, c in health["failures"].items())
    head = f"{failed} of {calls} VLM calls failed ({100 * failed / calls:.0f}%: {kinds}): "
    if 2 * health["transport"] > failed:
        return head + (
            "the model was mostly unavailable (transport failures); episodes where most "
            "calls failed are error records (vlm_unavailable), not the method's failures, "
            "and a resume reruns them"
        )
    return head + (
        "the model answered, but mostly not in a usable form; these results measure "
        "that backbone's replies"
    )


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def build_report(
    run_dir: str | os.PathLike,
    records: Sequence[EpisodeRecord] | None = None,
    figures: bool = True,
    trajectories: Sequence[int] | None = None,
) -> Report:
    """Write the summary files (and figures, if matplotlib is installed) of a run directory.

    ``records`` defaults to the directory's own; ``trajectories`` lists the episode
    indices whose run-0 trajectories are plotted over the town (default: the first
    episode of each method).
    """
    rd = RunDir(run_dir)
    records = list(records) if records is not None else rd.records()
    config = rd.read_config() or {}
    summaries = summarize(records)
    attr = attribution_table(records)
    errors = [r for r in records if not r.ok]
    health = vlm_health(records)
    with_published = published.applies_to(r.suite for r in records)  # town10hd only
    table = markdown_table(summaries, with_published, bases=row_bases(records))
    files: list[Path] = []

    summary_json = {m: s.summary_row() for m, s in summaries.items()}
    p = rd.path / "summary.json"
    _write(p, json.dumps(jsonable(summary_json), indent=2, allow_nan=False) + "\n")
    files.append(p)

    details = {
        "methods": {m: s.to_dict() for m, s in summaries.items()},
        "attribution": attr,
        "errors": [
            {"key": list(r.key), "kind": r.error_kind, "error": (r.error or "")[-2000:]}
            for r in errors
        ],
        "vlm": health,
        "published": {
            "label": published.LABEL,
            "source": published.SOURCE,
            "rows": {k: v for k, v in published.PUBLISHED.items()},
            "other": published.PUBLISHED_OTHER,
        },
        "config": config,
    }
    p = rd.path / "details.json"
    _write(p, json.dumps(jsonable(details), indent=2, allow_nan=False) + "\n")
    files.append(p)

    rows = _csv_rows(summaries, with_published)
    p = rd.path / "summary.csv"
    fields = ["method", "source", "episodes"] + [
        c for k, _ in TABLE_COLUMNS for c in (k, f"{k}_std")
    ]
    with p.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if row.get(k) is None else row[k]) for k in fields})
    files.append(p)

    notes: list[str] = []
    note = vlm_note(health)
    if note:
        notes.append(note)
    figure_files: list[Path] = []
    if figures:
        from agc_agents.bench import plots

        if not plots.available():
            notes.append(
                "figures skipped: matplotlib is not installed (pip install 'agc-vln[plots]')"
            )
        if plots.available():
            for axis, teams in ablation_groups(summaries).items():
                if len(teams) > 1:
                    fp = rd.path / "figures" / f"ablation_{axis}.png"
                    plots.plot_ablation_methods(teams, axis, fp, title=f"SR_joint by {axis}")
                    figure_files.append(fp)
                for team, rows_ in teams.items():
                    fp = rd.path / "figures" / f"ablation_{axis}_{team}.png"
                    plots.plot_ablation(rows_, axis, fp, title=f"{team}: {axis}")
                    figure_files.append(fp)
            chosen = _chosen_trajectories(records, trajectories)
            for r in chosen:
                fp = (
                    rd.path
                    / "figures"
                    / f"trajectory_{_safe(r.method)}_{r.episode:03d}_r{r.run}.png"
                )
                if plots.plot_trajectory(r, fp):
                    figure_files.append(fp)
    files += figure_files

    md = [
        "# agc-vln benchmark summary",
        "",
        _config_line(config, records),
        "",
        "Rates in percent of runs; NE, time and path lengths in metres / sim seconds as "
        "mean±std (means over all runs, sample std over the distinct draws). Runs "
        "(episodes): runs counted and the distinct episodes they cover. "
        + (
            f"Rows labelled *{published.LABEL}* are the paper's numbers ({published.SOURCE}) "
            "on its Town10HD pairs, not ours. "
            if with_published
            else ""
        )
        + "Definitions: docs/metrics.md.",
        "",
        table,
        *identical_runs_markdown(summaries),
        *identical_levels_markdown(records),
        "",
        "## SR_joint by road distance (UGV start to goal, shortest drivable path)",
        "",
        distance_bins_markdown(records),
        "",
        "## Failure attribution (jointly failed episodes, first deviating stage)",
        "",
        attribution_markdown(attr),
        "",
        "## Per-agent SPL and VLM use",
        "",
        "| Method | SPL_UAV | SPL_UGV | VLM failures / ep | tokens | cost (USD) "
        "| UGV collisions / ep | errors |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for m, s in summaries.items():
        md.append(
            f"| {m} | {_fmt_rate(s.SPL_UAV)} | {_fmt_rate(s.SPL_UGV)} | "
            f"{_fmt_stat(s.vlm_failures)} | {s.tokens} | {s.cost_usd:.4f} | "
            f"{_fmt_stat(s.collisions_ugv)} | {s.errors} |"
        )
    md += ["", "## Collisions by kind (contact events per episode, mean)", ""]
    md += collisions_markdown(summaries)
    groups = ablation_groups(summaries)
    if groups:
        md += ["", "## Ablations", ""]
        for axis, teams in groups.items():
            if len(teams) > 1:
                md += [f"### {axis}: SR_joint of each method", "", *by_method_markdown(teams), ""]
            for team, rows_ in teams.items():
                md += [f"### {team}: {axis}", "", "| value | SR_UAV | SR_UGV | SR_joint | SPL |"]
                md.append("|---|---|---|---|---|")
                for s in rows_:
                    md.append(
                        f"| {s.variant.get('value')} | {_fmt_rate(s.SR_UAV)} | "
                        f"{_fmt_rate(s.SR_UGV)} | {_fmt_rate(s.SR_joint)} | {_fmt_rate(s.SPL)} |"
                    )
                md.append("")
    if notes:
        md += ["", "## Notes", ""] + [f"- {n}" for n in notes]
    if errors:
        by_kind: dict[str, int] = {}
        for r in errors:
            by_kind[r.error_kind or "exception"] = by_kind.get(r.error_kind or "exception", 0) + 1
        kinds = ", ".join(f"{k}: {c}" for k, c in sorted(by_kind.items()))
        md += ["", f"## Errors ({len(errors)} episodes, not counted; {kinds})", ""]
        for r in errors[:20]:
            last = (r.error or "").strip().splitlines()[-1:] or [""]
            md.append(f"- {r.method} / {r.suite} / episode {r.episode} / run {r.run}: `{last[0]}`")
    if figure_files:
        md += ["", "## Figures", ""]
        md += [f"![{fp.stem}](figures/{fp.name})" for fp in figure_files]
    p = rd.path / "summary.md"
    _write(p, "\n".join(md) + "\n")
    files.insert(0, p)
    return Report(summaries, attr, table, files, errors, health, notes)


def suites_markdown(records: Sequence[EpisodeRecord], notes: dict[str, str] | None = None) -> str:
    """One section per suite of ``records`` (in order of first appearance; records of
    several run directories may be mixed): the results table (the paper's rows beside
    the ``town10hd`` suite's only), SR_joint by road distance and the failure
    attribution. ``notes`` adds a line under a suite's heading (e.g. how long it took)."""
    by_suite: dict[str, list[EpisodeRecord]] = {}
    for r in records:
        by_suite.setdefault(r.suite, []).append(r)
    md: list[str] = []
    for suite, rs in by_suite.items():
        runs, episodes = len({r.run for r in rs}), len({r.episode for r in rs})
        errors = sum(not r.ok for r in rs)
        line = f"{episodes} episode{'s' * (episodes != 1)} x {runs} run{'s' * (runs != 1)}"
        line += f", {len(rs)} records"
        line += f" ({errors} errors, not counted)." if errors else "."
        if notes and notes.get(suite):
            line += " " + notes[suite]
        md += [
            f"## Suite `{suite}`",
            "",
            line,
            "",
            markdown_table(summarize(rs), published.applies_to([suite]), row_bases(rs)),
            "",
            "SR_joint by road distance (UGV start to goal, shortest drivable path):",
            "",
            distance_bins_markdown(rs),
            "",
            "Failure attribution (jointly failed episodes, first deviating stage):",
            "",
            attribution_markdown(attribution_table(rs)),
            "",
        ]
    return "\n".join(md)


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def _chosen_trajectories(
    records: Sequence[EpisodeRecord], episodes: Sequence[int] | None
) -> list[EpisodeRecord]:
    ok = [r for r in records if r.ok and r.run == min((x.run for x in records), default=0)]
    if episodes is None:
        seen: dict[str, EpisodeRecord] = {}
        for r in sorted(ok, key=lambda r: r.episode):
            seen.setdefault(r.method, r)
        return list(seen.values())
    want = set(episodes)
    return [r for r in ok if r.episode in want]


def _config_line(config: dict[str, Any], records: Sequence[EpisodeRecord]) -> str:
    suites = sorted({r.suite for r in records})
    vlm = config.get("vlm", {})
    model = vlm.get("model", "?") if isinstance(vlm, dict) else vlm
    return (
        f"Suite: {', '.join(suites) or '?'} · VLM: {model} · seed: {config.get('seed', '?')} · "
        f"records: {len(records)}"
    )
