"""The benchmark harness: episode runner, records, metrics, failure attribution, reports.

Programmatic use::

    from agc_agents.bench import BenchConfig, run_benchmark
    report = run_benchmark(BenchConfig(out="results/demo", methods=("agc-vln",), runs=1,
                                       episodes=(0, 1, 2)))
    print(report.table)

``agc-vln bench`` / ``ablate`` / ``report`` (:mod:`agc_agents.cli`) wrap the same calls.
Names are imported on first use so ``import agc_agents.bench.records`` stays light.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "BenchConfig": "agc_agents.bench.batch",
    "Variant": "agc_agents.bench.batch",
    "ablation_variants": "agc_agents.bench.ablations",
    "AXES": "agc_agents.bench.ablations",
    "make_specs": "agc_agents.bench.batch",
    "run_benchmark": "agc_agents.bench.batch",
    "EpisodeSpec": "agc_agents.bench.runner",
    "VLMSpec": "agc_agents.bench.runner",
    "run_episode": "agc_agents.bench.runner",
    "derive_seed": "agc_agents.bench.runner",
    "EpisodeRecord": "agc_agents.bench.records",
    "AgentOutcome": "agc_agents.bench.records",
    "RunDir": "agc_agents.bench.records",
    "read_records": "agc_agents.bench.records",
    "summarize": "agc_agents.bench.metrics",
    "attribute": "agc_agents.bench.attribution",
    "build_report": "agc_agents.bench.report",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'agc_agents.bench' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
