"""``clearway calibrate``: stereo calibration from chessboard image pairs, written as OpenCV YAML."""

from __future__ import annotations

import glob
from pathlib import Path

import click

from ..errors import InputError, SourceError
from ..io.decode import IMAGE_SUFFIXES
from .common import handle_errors


def _images(spec: str) -> list[Path]:
    p = Path(spec)
    files = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES) if p.is_dir() else \
        sorted(Path(f) for f in glob.glob(spec))
    if not files:
        raise SourceError(f"no images found for '{spec}' (a folder or a glob like 'left/*.png')")
    return files


def _pattern(text: str) -> tuple[int, int]:
    try:
        cols, rows = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--pattern must look like 9x6 (inner corners), got '{text}'") from None
    if cols < 2 or rows < 2:
        raise InputError(f"--pattern needs at least 2x2 inner corners, got '{text}'")
    return cols, rows


@click.command(name="calibrate")
@click.argument("left")
@click.argument("right", required=False)
@click.option("--pattern", default="9x6", show_default=True,
              help="inner corners, columns x rows (a 10x7-square board is 9x6)")
@click.option("--square", "square_m", type=float, default=0.025, show_default=True,
              help="chessboard square size in metres")
@click.option("--side-by-side", is_flag=True, help="LEFT holds side-by-side frames (left half | right half)")
@click.option("-o", "--output", default="stereo_calibration.yaml", show_default=True, type=click.Path(dir_okay=False))
@handle_errors
def command(left: str, right: str | None, pattern: str, square_m: float, side_by_side: bool, output: str) -> None:
    """Compute a stereo calibration from chessboard image pairs LEFT and RIGHT (folders or globs).

    Pairs are matched by sorted file name. Prints the RMS reprojection error and writes OpenCV
    YAML (K1 D1 K2 D2 R T, T in metres) for stereo.calibration.
    """
    import cv2

    from ..stereo.chessboard import calibrate_stereo
    from ..stereo.rectify import split_side_by_side

    pat = _pattern(pattern)
    lefts_p = _images(left)
    if side_by_side:
        frames = [cv2.imread(str(p)) for p in lefts_p]
        pairs = [split_side_by_side(f) for f in frames]
        lefts, rights = [a for a, _ in pairs], [b for _, b in pairs]
    else:
        if right is None:
            raise InputError("give the RIGHT images too, or --side-by-side")
        rights_p = _images(right)
        if len(rights_p) != len(lefts_p):
            raise InputError(f"{len(lefts_p)} left images but {len(rights_p)} right images")
        lefts = [cv2.imread(str(p)) for p in lefts_p]
        rights = [cv2.imread(str(p)) for p in rights_p]
    for p, img in zip(lefts_p, lefts):
        if img is None:
            raise SourceError(f"cannot read image {p}")
    if any(img is None for img in rights):
        raise SourceError("cannot read one of the right images")
    res = calibrate_stereo(lefts, rights, pat, square_m)
    out = res.calibration.save_yaml(output, rms=res.rms_px)
    c = res.calibration
    click.echo(f"pairs used: {len(res.used_pairs)} of {len(lefts)}")
    click.echo(f"RMS reprojection error: {res.rms_px:.4f} px")
    click.echo(f"focal (rectified): {c.focal_px:.2f} px, baseline: {c.baseline_m:.4f} m, "
               f"size {c.image_size[0]}x{c.image_size[1]}")
    click.echo(f"written: {out}")
