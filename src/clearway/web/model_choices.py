"""Which models a browser may pick: registry names and the files of the server's model folders.

The sidebar never takes a path. The server is started with models (``--set
detector.model=...``, presets, ``web.model_dirs``); a visitor chooses among the
registry names of the task and the model files found in those folders when
the server started. Anything else is refused with one message that does not
say whether such a file exists.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ModelError
from ..models.registry import ENTRIES

MODEL_SUFFIXES = (".onnx", ".tflite", ".pt")
NONE = "(none)"


@dataclass(frozen=True)
class ModelChoices:
    """The models one sidebar field offers.

    Attributes:
        task: ``"detect"`` or ``"depth"`` (registry entries of that task).
        names: registry names.
        files: label shown in the page -> absolute path of the file.
    """

    task: str
    names: tuple[str, ...] = ()
    files: dict[str, str] = field(default_factory=dict)

    def options(self) -> list[str]:
        """What the select box lists: ``(none)``, the file labels, then the registry names."""
        return [NONE, *self.files, *self.names]

    def label_of(self, value: str | None) -> str:
        """The option for a config value (a registry name or an offered file's path)."""
        if not value:
            return NONE
        if value in self.names:
            return value
        resolved = str(Path(value).expanduser().resolve())
        for label, path in self.files.items():
            if path == resolved:
                return label
        raise ModelError(f"{value!r} is not one of the models this server offers")

    def resolve(self, choice: str | None) -> str | None:
        """The config value for an option; a :class:`ModelError` (same words whether or not it exists) otherwise."""
        if choice is None or choice == NONE or choice == "":
            return None
        if choice in self.names:
            return choice
        if choice in self.files:
            return self.files[choice]
        raise ModelError("that model is not one of the models this server offers "
                         "(registry names and the files of its model folders)")


def model_choices(task: str, startup_models: list[str | None], model_dirs: list[str]) -> ModelChoices:
    """The choices of ``task``: its registry names, the start-up model files and the files of their folders.

    ``startup_models`` are config values (registry names or paths) the server was started with;
    ``model_dirs`` are folders listed in ``web.model_dirs``. Only files ending in
    :data:`MODEL_SUFFIXES`, directly in those folders, are offered.
    """
    names = tuple(e.name for e in ENTRIES if e.task == task)
    paths: list[Path] = []
    folders: list[Path] = [Path(d).expanduser().resolve() for d in model_dirs]
    for value in startup_models:
        if not value or value in names:
            continue
        p = Path(value).expanduser().resolve()
        if p.is_file():
            paths.append(p)
            folders.append(p.parent)
    for folder in dict.fromkeys(folders):
        if folder.is_dir():
            paths.extend(sorted(q for q in folder.iterdir() if q.suffix.lower() in MODEL_SUFFIXES and q.is_file()))
    unique = list(dict.fromkeys(paths))
    counts: dict[str, int] = {}
    for p in unique:
        counts[p.name] = counts.get(p.name, 0) + 1
    files = {(p.name if counts[p.name] == 1 else f"{p.parent.name}/{p.name}"): str(p) for p in unique}
    return ModelChoices(task, names, files)
