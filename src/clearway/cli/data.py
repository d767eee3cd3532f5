"""``clearway data``: convert annotations to a YOLO dataset, (re)split it, check it."""

from __future__ import annotations

from pathlib import Path

import click

from .common import handle_errors


@click.group(name="data", help="Convert, split and check labelled detection datasets (YOLO layout).")
def command() -> None:
    pass


def _split_options(fn):
    fn = click.option("--block", type=int, default=1, show_default=True,
                      help="also group N consecutive numbered frames (video) into one split")(fn)
    fn = click.option("--seed", type=int, default=0, show_default=True, help="split seed")(fn)
    fn = click.option("--split", "ratios", default="80/10/10", show_default=True,
                      help="train/val/test ratios; 'none' puts everything in train")(fn)
    return fn


@command.command(name="convert", help="Convert COCO JSON, Pascal VOC, KITTI label_2, Udacity CSV or a YOLO "
                 "folder into one YOLO dataset (images/, labels/, train/val/test.txt, data.yaml).")
@click.argument("source", type=click.Path(exists=True))
@click.argument("out", type=click.Path(file_okay=False))
@click.option("--format", "fmt", type=click.Choice(["auto", "coco", "voc", "kitti", "udacity", "yolo"]),
              default="auto", show_default=True)
@click.option("--images", type=click.Path(exists=True, file_okay=False), default=None,
              help="image folder (COCO file_name root, KITTI image_2, Udacity frames)")
@click.option("--map", "mapping", multiple=True, metavar="OLD=NEW",
              help="rename / merge a class (several OLD to one NEW); OLD= drops it (repeatable)")
@click.option("--classes", default=None, help="comma-separated output classes in id order (others dropped)")
@_split_options
@click.option("--link", is_flag=True, help="hard-link images instead of copying them")
@click.option("--strict", is_flag=True, help="refuse to convert when the source has any problem")
@handle_errors
def convert_cmd(source: str, out: str, fmt: str, images: str | None, mapping: tuple[str, ...], classes: str | None,
                ratios: str, seed: int, block: int, link: bool, strict: bool) -> None:
    from ..datasets import convert, parse_mapping, parse_ratios

    r = None if ratios.lower() == "none" else parse_ratios(ratios)
    names = [c.strip() for c in classes.split(",") if c.strip()] if classes else None
    yml, ds, report, assignment = convert(source, out, fmt, images=images, mapping=parse_mapping(mapping),
                                          classes=names, ratios=r, seed=seed, block=block, link=link, strict=strict)
    for issue in ds.issues:
        click.echo(f"skipped: {issue}", err=True)
    counts = {s: sum(1 for v in assignment.values() if v == s) for s in ("train", "val", "test")}
    click.echo(f"{len(ds.samples)} images, {sum(len(s.boxes) for s in ds.samples)} boxes, classes "
               f"{', '.join(ds.classes)}; split train {counts['train']} / val {counts['val']} / "
               f"test {counts['test']} (seed {seed}, block {block})")
    if report.dropped:
        click.echo("dropped boxes: " + ", ".join(f"{k} {v}" for k, v in report.dropped.items()))
    if ds.issues:
        click.echo(f"{len(ds.issues)} problem(s) skipped (listed on stderr)")
    click.echo(f"wrote {yml}")


@command.command(name="split", help="Re-split a YOLO dataset written by `data convert` (rewrites train/val/test.txt "
                 "and data.yaml), keeping near-duplicates together.")
@click.argument("dataset", type=click.Path(exists=True))
@_split_options
@handle_errors
def split_cmd(dataset: str, ratios: str, seed: int, block: int) -> None:
    import yaml

    from ..datasets import grouped_split, parse_ratios, read_yolo
    from ..errors import InputError

    src = Path(dataset)
    yml = src / "data.yaml" if src.is_dir() else src
    ds, _ = read_yolo(yml)
    root = yml.parent
    try:
        rel = [s.image.resolve().relative_to(root.resolve()) for s in ds.samples]
    except ValueError:
        raise InputError(f"{yml}: images must lie inside the dataset folder {root} to be re-split") from None
    r = (1.0, 0.0, 0.0) if ratios.lower() == "none" else parse_ratios(ratios)
    splits = grouped_split([p.stem for p in rel], r, seed, block)
    doc = yaml.safe_load(yml.read_text())
    for name in ("train", "val", "test"):
        members = [f"./{p.as_posix()}" for p, s in zip(rel, splits) if s == name]
        lst = root / f"{name}.txt"
        if members:
            lst.write_text("".join(m + "\n" for m in members))
            doc[name] = lst.name
        else:
            lst.unlink(missing_ok=True)
            doc.pop(name, None)
        click.echo(f"{name}: {len(members)} images")
    doc.pop("path", None)
    yml.write_text(yaml.safe_dump(doc, sort_keys=False, allow_unicode=True))
    click.echo(f"wrote {yml}")


@command.command(name="check", help="Counts, box statistics, near-duplicate leaks between splits and every "
                 "broken file or label (with its line) of a YOLO dataset. Exit 1 when anything is wrong.")
@click.argument("dataset", type=click.Path(exists=True))
@click.option("--block", type=int, default=1, show_default=True, help="frame grouping used for the leak check")
@handle_errors
def check_cmd(dataset: str, block: int) -> None:
    import sys

    from ..datasets import check_dataset

    report = check_dataset(dataset, block)
    for line in report.lines():
        click.echo(line)
    if not report.ok:
        sys.exit(1)
