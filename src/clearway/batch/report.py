"""The merged report of a batch: one row per input, in input order, the same for Ray and serial runs.

``write_run_report`` writes ``OUT/report.md`` and ``OUT/report.json``; ``write_eval_report`` writes the
``clearway eval`` report (``report.md``, ``results.json``, plots) of every dataset's results in input
order, plus ``OUT/batch.json`` with each dataset's status. Only wall-clock-dependent fields differ between
two runs of the same batch: timings (``seconds``, ``time_s``, FPS, stage medians), the watchdog's fail-safe events (it
fires when a frame takes longer than ``pipeline.stale_after_s``, e.g. on a loaded machine) and the reader's
prefetch counters (``source``); :func:`comparable` drops them. The per-frame records are identical.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..serialise import markdown_table

TIMING_KEYS = frozenset({"seconds", "time_s", "wall_s", "fps", "stage_ms", "fail_safe_events", "source"})


@dataclass
class ItemOutcome:
    """What became of one input. ``status`` is ``ok``, ``failed`` (after every retry) or ``cancelled``."""

    name: str
    spec: str
    status: str
    attempts: int
    error: str | None = None
    summary: dict[str, Any] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)
    evals: list[Any] = field(default_factory=list)
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "spec": self.spec, "status": self.status, "attempts": self.attempts,
                "error": self.error, "summary": self.summary, "files": self.files,
                "evals": [e.to_dict() for e in self.evals], "seconds": self.seconds}


def comparable(data: Any) -> Any:
    """``data`` without its timing fields (recursively), for comparing two runs of the same work."""
    if isinstance(data, dict):
        return {k: comparable(v) for k, v in data.items() if k not in TIMING_KEYS}
    if isinstance(data, list):
        return [comparable(v) for v in data]
    return data


def _decisions(summary: dict[str, Any]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(summary.get("decisions", {}).items())) or "–"


def run_table(outcomes: list[ItemOutcome]) -> str:
    """Markdown table: input, status, attempts, frames, failed frames, fail-safe events, decisions, FPS, error."""
    return markdown_table(
        ["input", "status", "attempts", "frames", "failed frames", "fail-safe events", "decisions", "FPS", "error"],
        [[o.name, o.status, o.attempts, o.summary.get("frames", "–"), o.summary.get("failed", "–"),
          o.summary.get("fail_safe_events", "–"), _decisions(o.summary), o.summary.get("fps", "–"),
          (o.error or "")[:160]]
         for o in outcomes])


def _totals(outcomes: list[ItemOutcome]) -> str:
    ok = sum(o.status == "ok" for o in outcomes)
    failed = sum(o.status == "failed" for o in outcomes)
    cancelled = sum(o.status == "cancelled" for o in outcomes)
    frames = sum(int(o.summary.get("frames", 0)) for o in outcomes)
    return f"{len(outcomes)} inputs: {ok} ok, {failed} failed, {cancelled} cancelled; {frames} frames"


def write_run_report(out_dir: str | Path, outcomes: list[ItemOutcome], *, title: str = "clearway batch run",
                     machine: dict[str, Any] | None = None) -> Path:
    """``OUT/report.md`` (table) and ``OUT/report.json`` (every outcome); returns the Markdown path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = [f"# {title}", "", _totals(outcomes), "", run_table(outcomes), ""]
    if machine:
        md += ["Machine: " + ", ".join(f"{k} {v}" for k, v in machine.items()), ""]
    path = out / "report.md"
    path.write_text("\n".join(md), encoding="utf-8")
    (out / "report.json").write_text(json.dumps([o.to_dict() for o in outcomes], indent=1, default=str),
                                     encoding="utf-8")
    return path


def write_eval_report(out_dir: str | Path, outcomes: list[ItemOutcome], *, kind: str,
                      machine: dict[str, Any] | None = None) -> Path:
    """The ``clearway eval`` report over every dataset's results (input order) and ``OUT/batch.json``."""
    from ..eval import report as R

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    evals = [e for o in outcomes for e in o.evals]
    path = R.write_report(out, evals, title=f"clearway batch eval {kind}", machine=machine)
    failed = [o for o in outcomes if o.status != "ok"]
    if failed:
        with path.open("a", encoding="utf-8") as fh:
            fh.write("\n## Datasets not scored\n\n" + run_table(failed) + "\n")
    (out / "batch.json").write_text(json.dumps([{k: v for k, v in o.to_dict().items() if k != "evals"}
                                                for o in outcomes], indent=1, default=str), encoding="utf-8")
    return path
