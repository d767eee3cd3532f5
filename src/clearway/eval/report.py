"""Markdown reports with matplotlib plots for ``clearway eval`` (and ``clearway bench``).

``write_report(out_dir, evals=..., bench=...)`` writes ``report.md``, ``results.json`` and one PNG
per plot: timing breakdown bars (bench), the raw / smoothed / GT visibility timeline of seed 000
Fig. 4 (grid), FSR/FUR per scenario (navigation), a GT-vs-predicted depth scatter (depth) and
distance error vs range (stereo). matplotlib is imported lazily (extra ``eval``), headless (Agg).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import OutputError, require
from ..serialise import markdown_table as _md
from .runners import EvalResult


def _plt() -> Any:
    mpl = require("matplotlib", "eval", "report plots")
    mpl.use("Agg")
    return require("matplotlib.pyplot", "eval", "report plots")


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


# --------------------------------------------------------------------------- plots


def plot_timing_breakdown(bench: Sequence[Any], path: Path) -> Path:
    """Stacked bars of stage medians (ms) per config; a stage with sub-steps (``detector.inference``, ...)
    is split into them plus the rest of the stage."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 1.4 + 0.9 * len(bench)))
    labels = [r.label for r in bench]
    segments: list[str] = []
    for r in bench:
        tops = [k for k in r.stages if "." not in k and k != "total"]
        for t in tops:
            subs = [k for k in r.stages if k.startswith(t + ".")]
            for k in [*subs, f"{t} (rest)" if subs else t]:
                if k not in segments:
                    segments.append(k)

    def value(r: Any, seg: str) -> float:
        if seg.endswith(" (rest)"):
            top = seg[: -len(" (rest)")]
            subs = sum(s.median for k, s in r.stages.items() if k.startswith(top + "."))
            return max(0.0, r.stages[top].median - subs) if top in r.stages else 0.0
        return r.stages[seg].median if seg in r.stages else 0.0

    left = np.zeros(len(bench))
    cmap = plt.get_cmap("tab20")
    for i, seg in enumerate(segments):
        vals = np.array([value(r, seg) for r in bench])
        ax.barh(labels, vals, left=left, color=cmap(i % 20), label=seg)
        left += vals
    for y, r in enumerate(bench):
        if not math.isnan(r.latency.median):
            ax.text(left[y], y, f" total {r.latency.median:.2f} ms", va="center", fontsize=8)
    ax.set_xlim(0, float(left.max(initial=1e-3)) * 1.3)
    ax.set_xlabel("median time per frame (ms)")
    ax.set_title("Timing breakdown per stage")
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    return _save(fig, path)


def plot_timeline(series: dict[str, Any], path: Path) -> Path:
    """Seed 000 Fig. 4: per-frame obstacle visibility, raw and smoothed against ground truth."""
    plt = _plt()
    frames = np.asarray(series["frames"])
    gt = np.asarray(series["gt"], float)
    fig, axes = plt.subplots(2, 1, figsize=(10, 4), sharex=True)
    for ax, key, title in ((axes[0], "raw", "(a) raw"), (axes[1], "smoothed", "(b) smoothed")):
        pred = np.asarray(series[key], float)
        acc = float((pred == gt).mean()) if gt.size else math.nan
        ax.step(frames, gt + 0.04, where="post", color="black", lw=1.5, label="real visibility (GT)")
        ax.step(frames, pred - 0.04, where="post", color="tab:red" if key == "raw" else "tab:blue", lw=1.2,
                label=f"{key} detection")
        ax.set_yticks([0, 1], ["absent", "visible"])
        ax.set_ylim(-0.3, 1.3)
        ax.set_title(f"{title} vs real visibility: accuracy {100 * acc:.2f} %", fontsize=10)
        ax.legend(fontsize=8, loc="upper right")
    axes[1].set_xlabel("frame")
    return _save(fig, path)


def plot_scenarios(series: dict[str, Any], path: Path) -> Path:
    """False-safe and false-unsafe rates (%) per scenario (seed 003 Fig. III)."""
    plt = _plt()
    sc = series["scenarios"]
    names = list(sc)
    fsr = [100 * (sc[n]["false_safe_rate"] or 0.0) for n in names]
    fur = [100 * (sc[n]["false_unsafe_rate"] or 0.0) for n in names]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(max(5, 1.6 * len(names)), 3.5))
    ax.bar(x - 0.2, fsr, 0.4, label="false-safe rate FP/(FP+TN)", color="tab:red")
    ax.bar(x + 0.2, fur, 0.4, label="false-unsafe rate FN/(FN+TP)", color="tab:orange")
    ax.set_xticks(x, names)
    ax.set_ylabel("%")
    ax.set_title("Safety errors per scenario")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_depth_scatter(series: dict[str, Any], path: Path) -> Path:
    """Predicted vs GT metric depth (a subsample of pixels), with the y = x line."""
    plt = _plt()
    gt, pred = np.asarray(series["gt"]), np.asarray(series["pred"])
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    ax.scatter(gt, pred, s=2, alpha=0.3)
    hi = float(max(gt.max(initial=1), pred.max(initial=1)))
    ax.plot([0, hi], [0, hi], "k--", lw=1)
    ax.set_xlabel("ground-truth depth (m)")
    ax.set_ylabel("predicted depth (m)")
    ax.set_title("Depth: predicted vs ground truth")
    return _save(fig, path)


def plot_range_errors(series: dict[str, Any], path: Path) -> Path:
    """Distance MAE and RMSE (m) per GT range bin."""
    plt = _plt()
    rows = series["ranges"]
    labels = [f"{r['range_m'][0]:g}-{r['range_m'][1]:g}" for r in rows]
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(max(5, 1.1 * len(rows)), 3.5))
    ax.bar(x - 0.2, [r["mae"] for r in rows], 0.4, label="MAE")
    ax.bar(x + 0.2, [r["rmse"] for r in rows], 0.4, label="RMSE")
    ax.set_xticks(x, labels)
    ax.set_xlabel("ground-truth distance (m)")
    ax.set_ylabel("error (m)")
    ax.set_title("Distance error vs range")
    ax.legend(fontsize=8)
    return _save(fig, path)


# --------------------------------------------------------------------------- tables


_ACTION_LEVEL = {"forward": 0, "slight_left": 0.5, "slight_right": 0.5, "caution": 1, "turn_left": 2,
                 "turn_right": 2, "stop": 3}


def plot_guidance_timeline(runs: dict[str, dict[str, Any]], path: Path, title: str = "") -> Path:
    """Decision timeline of one or more runs (e.g. before / after) over the labels of one clip.

    Each run is a guidance ``series`` (``times``, ``actions``, ``label_times``, ``label_unsafe``,
    ``spoken``); the top panel shows the labels (blocked / clear / unsure), one panel per run shows
    its action level (forward, slight, caution, turn, stop) with spoken messages as ticks."""
    plt = _plt()
    names = list(runs)
    fig, axes = plt.subplots(len(names) + 1, 1, figsize=(10, 1.4 + 1.6 * len(names)), sharex=True)
    first = runs[names[0]]
    lt = np.asarray(first["label_times"], float)
    lu = first["label_unsafe"]
    ax = axes[0]
    for t, u in zip(lt, lu):
        color = "#888888" if u is None else ("#d62728" if u else "#2ca02c")
        ax.axvspan(t - 1 / 6, t + 1 / 6, color=color, alpha=0.8, lw=0)
    ax.set_yticks([])
    ax.set_ylabel("label", rotation=0, ha="right", va="center")
    ax.set_title(title or "labels: red = blocked, green = clear, grey = unsure")
    for ax, name in zip(axes[1:], names):
        s = runs[name]
        t = np.asarray(s["times"], float)
        lvl = np.array([_ACTION_LEVEL.get(a, 3) for a in s["actions"]], float)
        ax.step(t, lvl, where="post", color="#1f77b4", lw=1.2)
        for tu, u in zip(lt, lu):
            if u:
                ax.axvspan(tu - 1 / 6, tu + 1 / 6, color="#d62728", alpha=0.12, lw=0)
        sp = [x[0] for x in s.get("spoken", [])]
        ax.plot(sp, [3.6] * len(sp), "v", color="#ff7f0e", ms=5, label=f"spoken ({len(sp)})")
        ax.set_yticks([0, 1, 2, 3], ["forward", "caution", "turn", "stop"])
        ax.set_ylim(-0.4, 4.0)
        ax.set_ylabel(name, rotation=0, ha="right", va="center")
        ax.legend(loc="upper right", fontsize=7, frameon=False)
    axes[-1].set_xlabel("time (s)")
    return _save(fig, path)


def _fmt(v: Any, pct: bool = False) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float):
        return f"{100 * v:.2f} %" if pct else f"{v:.4g}"
    return str(v)


def section(result: EvalResult) -> str:
    """The Markdown tables of one eval result."""
    m = result.metrics
    lines = [f"## {result.kind}: `{result.data}`", ""]
    if result.kind == "grid":
        keys = (("per frame, raw", "frame_raw"), ("per frame, smoothed", "frame_smoothed"),
                ("per cell, raw", "cell_raw"), ("per cell, smoothed", "cell_smoothed"))
        rows = [[name, _fmt(m[key]["accuracy"], True), _fmt(m[key]["precision"], True),
                 _fmt(m[key]["recall"], True), m[key]["n"]] for name, key in keys if key in m]
        lines.append(_md(["grid", "accuracy", "precision", "recall", "samples"], rows))
    elif result.kind == "navigation":
        sc = {"overall": m["overall"], **m.get("scenarios", {})}
        rows = [[n, s["n"], _fmt(s["accuracy"], True), _fmt(s["false_safe_rate"], True),
                 _fmt(s["false_unsafe_rate"], True), _fmt(s["direction_accuracy"], True)] for n, s in sc.items()]
        lines.append(_md(["scenario", "frames", "accuracy", "FSR", "FUR", "direction acc."], rows))
        lines.append("\nPositive class = safe. FSR = FP/(FP+TN), FUR = FN/(FN+TP) (seed 003 eq. 4.1-4.3).")
    elif result.kind == "depth":
        rows = [[i["name"], i.get("group", ""), i["gt_pixels"], _fmt(i.get("abs_rel")), _fmt(i.get("rmse")),
                 _fmt(i.get("delta1")), _fmt(i.get("spearman")), _fmt(i.get("scale"))] for i in result.items]
        for g, gm in m.get("groups", {}).items():
            rows.append([f"**{g} (mean of {gm['images']})**", g, gm["gt_pixels"], _fmt(gm["abs_rel"]),
                         _fmt(gm["rmse"]), _fmt(gm["delta1"]), _fmt(gm["spearman"]), ""])
        rows.append(["**mean**", "", m.get("gt_pixels", ""), _fmt(m["abs_rel"]), _fmt(m["rmse"]), _fmt(m["delta1"]),
                     _fmt(m["spearman"]), ""])
        lines.append(_md(["image", "group", "GT pixels", "AbsRel", "RMSE (m)", "delta1", "Spearman", "scale"], rows))
    elif result.kind == "detection":
        lines.append(_md(["images", "GT boxes", "mAP@0.5", "mAP@0.5:0.95", f"P@{m['conf']}", f"R@{m['conf']}",
                          f"F1@{m['conf']}"],
                         [[m["images"], m["gt_boxes"], _fmt(m["map50"]), _fmt(m["map50_95"]), _fmt(m["precision"]),
                           _fmt(m["recall"]), _fmt(m["f1"])]]))
        if m.get("per_class"):
            lines.append("")
            lines.append(_md(["class", "AP@0.5", "AP@0.5:0.95"],
                             [[k, _fmt(v["ap50"]), _fmt(v["ap50_95"])] for k, v in m["per_class"].items()]))
    elif result.kind == "stereo":
        bads = [k for k in m if k.startswith("bad") and not k.endswith("_all")]
        all2 = ["bad2_all"] if "bad2_all" in m else []
        base = [k for k in ("baseline_bad2", "baseline_bad2_all", "baseline_coverage") if k in m]
        nd = ["ndisp"] if any("num_disparities" in i for i in result.items) else []
        names = {"bad2_all": "bad2 (holes bad)", "baseline_bad2": "baseline bad2",
                 "baseline_bad2_all": "baseline bad2 (holes bad)", "baseline_coverage": "baseline coverage"}
        header = ["pair", *nd, "EPE (px)", *bads, *[names[k] for k in all2], "coverage", *[names[k] for k in base],
                  "dist. MAE (m)", "dist. RMSE (m)"]
        rows = [[i["name"], *[i.get("num_disparities", "-") for _ in nd], _fmt(i.get("epe")),
                 *[_fmt(i.get(b), True) for b in bads], *[_fmt(i.get(k), True) for k in all2],
                 _fmt(i.get("coverage"), True), *[_fmt(i.get(k), True) for k in base],
                 _fmt(i.get("distance_mae_m")), _fmt(i.get("distance_rmse_m"))] for i in result.items]
        lines.append(_md(header, rows))
        if m.get("distance_by_range"):
            lines.append("")
            lines.append(_md(["range (m)", "pixels", "MAE (m)", "RMSE (m)", "median abs. error (m)"],
                             [[f"{r['range_m'][0]:g}-{r['range_m'][1]:g}", r["n"], _fmt(r["mae"]), _fmt(r["rmse"]),
                               _fmt(r.get("median_ae"))] for r in m["distance_by_range"]]))
        if m.get("object_distance_by_range"):
            lines += ["", f"Per-object distance ({m['objects']} objects):", ""]
            lines.append(_md(["range (m)", "objects", "unknown", "MAE (m)", "RMSE (m)"],
                             [[f"{r['range_m'][0]:g}-{r['range_m'][1]:g}", r["n"], r.get("unknown", 0),
                               _fmt(r["mae"]), _fmt(r["rmse"])] for r in m["object_distance_by_range"]]))
            lines += ["", _md(["pair", "class", "box (px)", "GT (m)", "stereo (m)", "error (m)"],
                              [[o["pair"], o["class"], o["xyxy"], _fmt(o["gt_m"]), _fmt(o["pred_m"]),
                                _fmt(o["error_m"])] for o in result.series.get("objects", [])])]
    elif result.kind == "guidance":
        rows = [["frames scored (unsure excluded)", f"{m['frames']} ({m['excluded_unsure']})"],
                ["false-safe rate (unsafe called safe)", _fmt(m["false_safe_rate"], True)],
                ["false-unsafe rate (safe called unsafe)", _fmt(m["false_unsafe_rate"], True)],
                ["direction agreement", f"{_fmt(m['direction_agreement'], True)} of {m['direction_frames']}"],
                ["STOP or CAUTION on safe frames", f"{m['stop_or_caution_on_safe']} of {m['safe_frames']}"],
                ["drop alarms on flat-ground frames", f"{m['drop_alarms_on_flat']} of {m['flat_frames']}"]]
        if m.get("duration_s") is not None:
            rows += [["decision changes per 10 s", _fmt(m["changes_per_10s"])],
                     ["spoken messages (per minute)", f"{m['spoken_messages']} ({_fmt(m['spoken_per_min'])})"],
                     ["unsafe episodes (missed)", f"{m['episodes']} ({m['missed_episodes']})"],
                     ["first warning delay, mean / max (s)", f"{_fmt(m['mean_delay_s'])} / {_fmt(m['max_delay_s'])}"],
                     ["duration (s)", _fmt(m["duration_s"])]]
        lines.append(_md(["metric", "value"], rows))
        lines.append("\nPositive class = safe; safe actions = forward, caution, slight left/right.")
        if not result.series.get("sequence", True):
            lines += ["", _md(["image", "label", "action", "rule", "message", "note"],
                              [[Path(i["image"]).name if i["image"] else i["frame"],
                                "unsafe" if i["unsafe"] else ("safe" if i["unsafe"] is False else "unsure"),
                                i["action"], i["rule"], i["message"], i["note"]] for i in result.items])]
    elif result.kind == "distance":
        from .distance import section as distance_section

        return distance_section(result)
    elif result.kind == "ttc":
        from .ttc import section as ttc_section

        return ttc_section(result)
    else:
        lines.append("```json\n" + json.dumps(result.to_dict()["metrics"], indent=2) + "\n```")
    if result.notes:
        lines += ["", *[f"- {n}" for n in result.notes]]
    return "\n".join(lines) + "\n"


def _plot_for(result: EvalResult, out_dir: Path, idx: int) -> Path | None:
    s = result.series
    name = f"{idx:02d}_{result.kind}"
    if result.kind == "grid" and s.get("frames"):
        return plot_timeline(s, out_dir / f"{name}_timeline.png")
    if result.kind == "navigation" and s.get("scenarios"):
        return plot_scenarios(s, out_dir / f"{name}_fsr_fur.png")
    if result.kind == "depth" and np.asarray(s.get("gt", ())).size:
        return plot_depth_scatter(s, out_dir / f"{name}_scatter.png")
    if result.kind == "guidance" and s.get("sequence") and s.get("times"):
        return plot_guidance_timeline({"decision": s}, out_dir / f"{name}_timeline.png")
    if result.kind == "stereo" and s.get("ranges"):
        return plot_range_errors(s, out_dir / f"{name}_range.png")
    return None


def write_report(out_dir: str | Path, evals: Sequence[EvalResult] = (), bench: Sequence[Any] = (),
                 title: str = "clearway evaluation", machine: dict[str, Any] | None = None) -> Path:
    """Write ``report.md`` (+ ``results.json`` and PNG plots) into ``out_dir``; returns the report path."""
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create report folder {out_dir}: {exc}") from None
    parts = [f"# {title}", ""]
    if machine:
        parts += ["Machine: " + ", ".join(f"{k} {v}" for k, v in machine.items()), ""]
    data: dict[str, Any] = {"evals": [r.to_dict() for r in evals]}
    if bench:
        from ..bench import pipeline_bench as pb

        img = plot_timing_breakdown(bench, out_dir / "bench_timing.png")
        md = pb.to_markdown(bench, machine or pb.machine_description())
        parts += [md.split("\n", 2)[2], f"![timing breakdown]({img.name})", ""]
        data["bench"] = pb.to_json(bench, machine)
    for i, r in enumerate(evals):
        parts.append(section(r))
        img = _plot_for(r, out_dir, i)
        if img is not None:
            parts += [f"![{r.kind}]({img.name})", ""]
    (out_dir / "results.json").write_text(json.dumps(data, indent=2, default=str), encoding="utf-8")
    report = out_dir / "report.md"
    report.write_text("\n".join(parts), encoding="utf-8")
    return report
