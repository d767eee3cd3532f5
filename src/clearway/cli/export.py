"""``clearway export``: checkpoint -> ONNX float -> ONNX int8 (QDQ static) [-> TFLite int8], with a report."""

from __future__ import annotations

from pathlib import Path

import click

from .common import handle_errors


@click.command(name="export", help="Export a trained model (Ultralytics .pt, FOMO best.pt or an ONNX float file) to "
               "ONNX float and ONNX int8 (ONNX Runtime static quantisation, QDQ, per-channel, calibrated on the "
               "train split), then score float vs int8 on the validation split and time both with clearway bench.")
@click.argument("model", type=click.Path(exists=True, dir_okay=False))
@click.option("--data", type=click.Path(exists=True), required=True, help="data.yaml of the training dataset")
@click.option("--out", type=click.Path(file_okay=False), default=None, help="output folder (default: export/ beside "
              "the model)")
@click.option("--imgsz", type=int, default=None, help="export size (default: the training size)")
@click.option("--calib", type=click.IntRange(min=1), default=100, show_default=True, help="calibration images")
@click.option("--calibration", type=click.Choice(["minmax", "entropy", "percentile"]), default="minmax",
              show_default=True)
@click.option("--quantize-tail", is_flag=True, help="also quantise the post-processing tail (see docs/training.md)")
@click.option("--split", default="val", show_default=True, help="split the report scores on")
@click.option("--bench-frames", type=click.IntRange(min=0), default=50, show_default=True,
              help="frames timed per model with clearway bench (0: no timing)")
@click.option("--tflite", is_flag=True, help="also TFLite full-int8 through onnx2tf (make tflite-env)")
@click.option("--no-report", is_flag=True, help="export only")
@handle_errors
def command(model: str, data: str, out: str | None, imgsz: int | None, calib: int, calibration: str,
            quantize_tail: bool, split: str, bench_frames: int, tflite: bool, no_report: bool) -> None:
    from ..datasets.yolo import read_yolo
    from ..errors import InputError
    from ..export.quantize import quantize_int8

    src = Path(model)
    out_dir = Path(out) if out else src.parent / "export"
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = src.stem
    if src.suffix == ".pt":
        from ..export.onnx_export import export_onnx

        float_path, _ = export_onnx(src, out_dir / f"{stem}_float.onnx", imgsz)
    elif src.suffix == ".onnx":
        float_path = src
    else:
        raise InputError(f"{src}: export takes a .pt checkpoint or an ONNX float model")
    click.echo(f"ONNX float: {float_path}")
    _, splits = read_yolo(data)
    calib_imgs = splits.get("train") or []
    int8_path = quantize_int8(float_path, out_dir / f"{stem}_int8.onnx", calib_imgs, calib, method=calibration,
                              exclude_tail=not quantize_tail)
    click.echo(f"ONNX int8 (QDQ, per-channel, {min(calib, len(calib_imgs))} calibration images, {calibration}): "
               f"{int8_path}")
    models = [float_path, int8_path]
    if tflite:
        from ..export.report import model_summary
        from ..export.tflite import export_tflite_int8

        info = model_summary(float_path)
        if info["family"] != "fomo":
            raise InputError("--tflite is for FOMO models: onnx2tf's full-integer YOLO puts one int8 scale on the "
                             "head's concat of pixel boxes and 0..1 scores (scale 1.9 measured), which erases the "
                             "scores; use the ONNX int8 model (docs/training.md)")
        names = ["background", *info["names"]]
        models.append(export_tflite_int8(float_path, out_dir / f"{stem}_int8.tflite", calib_imgs, names, calib))
        click.echo(f"TFLite int8 (onnx2tf, full integer, per-channel): {models[-1]}")
    if no_report:
        return
    _report(models, data, split, out_dir, bench_frames)


def _report(models: list[Path], data: str, split: str, out_dir: Path, bench_frames: int) -> None:
    from ..export.report import detector_snippet, evaluate_model, model_summary, write_report

    scores, configs = [], []
    for p in models:
        info = model_summary(p)
        s = evaluate_model(p, data, split)
        scores.append(s)
        conf = 0.5 if info["family"] == "fomo" else 0.25
        cfg = out_dir / f"{p.stem}{'_tflite' if p.suffix == '.tflite' else ''}.toml"
        cfg.write_text(detector_snippet(p, info["family"], info["names"], info["input"], conf))
        configs.append(cfg)
        click.echo(f"{p.name}: {s.family} on {s.images} {split} images: mAP50 {s.map50}, cell F1 {s.cell.get('f1')}, "
                   f"centroid P {s.centroid.get('precision')} R {s.centroid.get('recall')}")
    extra = ""
    if bench_frames:
        from ..bench import pipeline_bench as pb
        from ..config import load_config

        results = []
        source = Path(data).parent / "images" if (Path(data).parent / "images").is_dir() else None
        for cfg in configs:
            results.append(pb.bench_config(load_config(cfg, None, []), cfg.stem, source, bench_frames,
                                           min(10, bench_frames)))
        table = pb.format_table(results)
        click.echo(table)
        extra = f"\n`clearway bench` ({bench_frames} frames each, same run):\n\n```\n{table}\n```\n"
    md = write_report(scores, out_dir, data, split, extra)
    click.echo(f"report: {md}; configs for any preset: {', '.join(str(c) for c in configs)}")
