"""Evaluation reports: the per-episode JSONL, summary.json / summary.md, and sweep tables.

The statistics are `navfusion.sim.metrics.aggregate` (mean, std and 95 % interval per metric,
overall and per category) and the tables its `format_table`; this module only reads and writes
them. A sweep (`navfusion-eval -m ...`) leaves one run folder per job; `sweep_table` puts the
runs' overall results side by side, e.g. the appendix noise table:

    python -m navfusion.evaluation.report multirun/eval/2024-01-01_12-00-00
"""
from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
import json
import math
from pathlib import Path

from navfusion.sim.metrics import COLUMNS, METRICS, aggregate, format_cell, format_table

EPISODES_JSONL = "episodes.jsonl"
EPISODES_LIST = "episodes.json"
SUMMARY_JSON = "summary.json"
SUMMARY_MD = "summary.md"
TABLE_METRICS = ("success", "spl", "soft_spl", "dts")
_RECORD_KEYS = ("index", "episode_id", "house", "category", "metrics", "steps")


def check_record(record, where: str = "record") -> dict:
    """`record` (a `run_episode` record, possibly read back from JSON) if well formed."""
    if not isinstance(record, Mapping):
        raise ValueError(f"{where}: expected an episode record dict, got {type(record).__name__}")
    missing = [k for k in _RECORD_KEYS if k not in record]
    if missing:
        raise ValueError(f"{where}: missing keys {missing}; an episode record has {list(_RECORD_KEYS)}")
    metrics = record["metrics"]
    if not isinstance(metrics, Mapping) or any(k not in metrics for k in METRICS):
        raise ValueError(f"{where}: metrics must hold {list(METRICS)}, got {metrics!r}")
    return dict(record)


def flat(records: Sequence[Mapping]) -> list[dict]:
    """One dict per record with the metrics at the top level and "category" (what
    `aggregate` reads)."""
    return [{**r["metrics"], "category": r["category"]} for r in records]


def summarise(records: Sequence[Mapping], bootstrap: int = 0, seed: int = 0) -> dict:
    """`aggregate` of the records, overall and by target category."""
    if len(records) == 0:
        raise ValueError("no episode records to summarise")
    records = [check_record(r, f"record {i}") for i, r in enumerate(records)]
    return aggregate(flat(records), by="category", bootstrap=bootstrap, seed=seed)


def stage_ms_per_step(records: Sequence[Mapping]) -> dict[str, float]:
    """Agent milliseconds per low-level step, per stage, over all records."""
    steps = sum(int(r["steps"]) for r in records)
    total: dict[str, float] = {}
    for r in records:
        for k, v in r.get("timings_s", {}).items():
            total[k] = total.get(k, 0.0) + float(v)
    return {k: 1e3 * v / max(steps, 1) for k, v in sorted(total.items())}


def write_episodes_jsonl(path, records: Sequence[Mapping]) -> None:
    """One JSON line per record, in the given order, without the embedded Episode (that goes
    to episodes.json)."""
    with open(path, "w", encoding="utf-8") as fh:
        for r in records:
            fh.write(json.dumps({k: v for k, v in r.items() if k != "episode"}, allow_nan=False) + "\n")


def read_episodes_jsonl(path) -> list[dict]:
    """Records written by `write_episodes_jsonl`; malformed lines raise ValueError naming them."""
    records = []
    with open(path, encoding="utf-8") as fh:
        for n, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                records.append(check_record(json.loads(line), f"{path}:{n}"))
            except json.JSONDecodeError as e:
                raise ValueError(f"{path}:{n}: not a JSON line ({e})") from None
    return records


def summary_document(records: Sequence[Mapping], config: Mapping, wall_s: float, bootstrap: int = 0,
                     seed: int = 0) -> dict:
    """The content of summary.json: `aggregate`'s result (count, metrics, groups by category),
    the agent's name, timing (wall seconds, steps, steps per second, ms per step per stage)
    and the config."""
    stats = summarise(records, bootstrap, seed)
    steps = sum(int(r["steps"]) for r in records)
    agent = config.get("agent", {}).get("name") if isinstance(config.get("agent"), Mapping) else None
    return {"agent": agent, **stats,
            "timing": {"wall_s": float(wall_s), "steps": steps, "steps_per_s": steps / wall_s if wall_s > 0 else None,
                       "episode_wall_s": float(sum(float(r.get("wall_s", 0.0)) for r in records)),
                       "ms_per_step": stage_ms_per_step(records)},
            "config": dict(config)}


def summary_markdown(doc: Mapping) -> str:
    """summary.md: a heading naming the run, the per-category table, and the timing line."""
    cfg = doc.get("config", {})
    sim, noise = cfg.get("sim", {}), cfg.get("noise", {})
    where = cfg.get("episodes_file") or f"split {cfg.get('split')}, schedule entries 0..{doc['count'] - 1}"
    lines = [f"# {doc.get('agent')} on {doc['count']} episodes ({where})", "",
             f"seed {cfg.get('seed')}; predictor {sim.get('predictor')}, renderer {sim.get('renderer')}, "
             f"{sim.get('width')}x{sim.get('height')}; depth noise {noise.get('depth_noise')}"
             f" (level {noise.get('depth_noise_level')}), actuation noise {noise.get('actuation_noise')}, "
             f"pose noise {noise.get('pose_noise')}; success mode {sim.get('success_mode')}", "",
             format_table(doc, TABLE_METRICS), ""]
    t = doc.get("timing")
    if t:
        stages = ", ".join(f"{k} {v:.2f}" for k, v in t["ms_per_step"].items())
        rate = f"{t['steps_per_s']:.1f}" if t.get("steps_per_s") else "n/a"
        lines.append(f"{t['steps']} steps in {t['wall_s']:.1f} s ({rate} steps/s over all workers); "
                     f"agent ms/step: {stages}")
    return "\n".join(lines) + "\n"


def write_summary(out_dir, records: Sequence[Mapping], config: Mapping, wall_s: float,
                  bootstrap: int = 0, seed: int = 0) -> dict:
    """Write summary.json and summary.md into `out_dir`; return the summary document."""
    out = Path(out_dir)
    doc = summary_document(records, config, wall_s, bootstrap, seed)
    text = json.dumps(_json_ready(doc), indent=2, allow_nan=False)
    (out / SUMMARY_JSON).write_text(text + "\n", encoding="utf-8")
    (out / SUMMARY_MD).write_text(summary_markdown(doc), encoding="utf-8")
    return doc


def _json_ready(o):
    """Strict JSON: tuples become lists, NaN (an interval of one episode) becomes null."""
    if isinstance(o, Mapping):
        return {str(k): _json_ready(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_json_ready(v) for v in o]
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def _stats_from_json(stats: Mapping) -> dict:
    """A metric's stats read back from JSON, null turned back into NaN."""
    nan = float("nan")
    lo, hi = stats.get("ci95") or (None, None)
    return {"mean": stats["mean"], "std": nan if stats.get("std") is None else stats["std"],
            "ci95": (nan if lo is None else lo, nan if hi is None else hi),
            "half_width": nan if stats.get("half_width") is None else stats["half_width"]}


def load_summary(path) -> dict:
    """A summary.json (or the run folder holding one); ValueError when it is not one."""
    p = Path(path)
    if p.is_dir():
        p = p / SUMMARY_JSON
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"cannot read summary {str(p)!r}: {e}") from None
    if not isinstance(doc, dict) or "metrics" not in doc or "count" not in doc:
        raise ValueError(f"{str(p)!r} is not a navfusion-eval summary.json")
    doc["metrics"] = {k: _stats_from_json(v) for k, v in doc["metrics"].items()}
    for g in doc.get("groups", {}).values():
        g["metrics"] = {k: _stats_from_json(v) for k, v in g["metrics"].items()}
    return doc


def sweep_table(run_dirs: Sequence, metrics: Sequence[str] = TABLE_METRICS) -> str:
    """Markdown table with one row per run (its folder name, usually the sweep's overrides)
    and its overall mean ± 95 % half-width per metric."""
    if len(run_dirs) == 0:
        raise ValueError("no runs to tabulate")
    unknown = [k for k in metrics if k not in COLUMNS]
    if unknown:
        raise ValueError(f"unknown metrics {unknown}; expected some of {list(COLUMNS)}")
    header = "| run | agent | episodes | " + " | ".join(COLUMNS[k][0] for k in metrics) + " |"
    lines = [header, "|" + "---|" * (len(metrics) + 3)]
    for d in run_dirs:
        doc = load_summary(d)
        cells = " | ".join(format_cell(doc["metrics"][k], k) for k in metrics)
        lines.append(f"| {Path(d).name} | {doc.get('agent')} | {doc['count']} | {cells} |")
    return "\n".join(lines)


def find_runs(root) -> list[Path]:
    """Run folders (holding summary.json) at or below `root`, sorted by path."""
    root = Path(root)
    if not root.exists():
        raise ValueError(f"{str(root)!r} does not exist")
    return sorted(p.parent for p in root.rglob(SUMMARY_JSON))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Tabulate navfusion-eval runs (e.g. a -m sweep folder).")
    parser.add_argument("paths", nargs="+", help="run folders or folders above them (a multirun dir)")
    args = parser.parse_args(argv)
    runs = [r for p in args.paths for r in find_runs(p)]
    if not runs:
        raise SystemExit(f"no summary.json under {args.paths}")
    print(sweep_table(runs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
