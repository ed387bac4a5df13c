"""Reference strategies shipped as program files (``*.mgp``).

Each file's first comment line says what the strategy is. ``load(name)`` parses one,
``names()`` lists them; the command line accepts these names wherever it takes a program file.
"""

from __future__ import annotations

from importlib import resources

from ..language import Genome, parse_program

__all__ = ["description", "load", "names", "text"]


def names() -> list[str]:
    return sorted(
        entry.name[: -len(".mgp")]
        for entry in resources.files(__package__).iterdir()
        if entry.name.endswith(".mgp")
    )


def text(name: str) -> str:
    if name not in names():
        raise KeyError(f"no reference strategy named {name!r} (known: {', '.join(names())})")
    return resources.files(__package__).joinpath(f"{name}.mgp").read_text(encoding="utf-8")


def load(name: str) -> Genome:
    return parse_program(text(name), source=f"strategy {name}")


def description(name: str) -> str:
    """The first comment line of the strategy file."""
    for line in text(name).splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
    return ""
