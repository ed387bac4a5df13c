"""monitorgp's top-level packages depend one way and talk to each other only through their interfaces.

A *unit* is a top-level part of monitorgp: a subpackage (``sim``, ``studies``, …), a top-level module
(``config``, ``__main__``) or the root package ``monitorgp`` itself. A unit's *interface* is its
``__all__`` (a package's in its ``__init__``, a module's in the module).

**Layers.** Units are ordered (``LAYERS``, lowest first); a module may import only from its own unit
or from a lower one — anywhere in the file, function-level imports included. So no import cycle
between units can form, and the analysis layers read ``reading`` ← ``studies`` ← ``report`` ← ``cli``:
reading never imports studies or report, studies never imports report.

**Interfaces.** For every module under src/monitorgp, an import from *another* unit

* names that unit itself: ``from ..sim import trace``, never ``from ..sim.world import ...`` nor
  ``import monitorgp.sim.world`` (a module's place inside a package is the package's business);
* imports only names in that unit's ``__all__``. A submodule imported as a module
  (``from ..sim import kernel``, ``from ..studies import paper``) counts as the interface only if its
  name is in ``__all__``: listing it there is how a package declares a public module;
* from the root package, imports a whole unit (``from .. import strategies``) or a name in the
  root's ``__all__`` (``__version__``);
* never imports a private name (one starting with ``_`` that is not a ``__dunder__``), listed or not.

Within a unit, modules import each other freely. Tests and benchmarks are not held to the rule.
Exceptions, if one is ever needed, are listed in ``KNOWN_EXCEPTIONS`` (none today); an entry
that no longer matches an import must be removed.
"""

from __future__ import annotations

import ast
import importlib
from dataclasses import dataclass
from pathlib import Path

import pytest

import monitorgp

SRC = Path(monitorgp.__file__).parent  # src/monitorgp

#: Lowest first; a unit may import only from itself and from units before it.
LAYERS = ["monitorgp", "config", "files", "language", "sim", "strategies", "evolve", "experiment", "yardsticks", "atlas",
          "reading", "studies", "report", "cli", "__main__"]

#: (importing file under src/monitorgp, module it imports from): imports let through for now, each with why.
#: All are in files other branches are changing; the lines to write instead are noted.
KNOWN_EXCEPTIONS: set[tuple[str, str]] = set()  # (module, imported unit): none left


@dataclass(frozen=True)
class Import:
    path: str  # importing file, relative to src/monitorgp
    line: int
    source: str  # absolute module imported from ("monitorgp.sim.world")
    names: tuple[str, ...]  # names imported (() for ``import monitorgp.x.y``)

    def __str__(self) -> str:
        names = ", ".join(self.names) if self.names else "(the module)"
        return f"{self.path}:{self.line}: from {self.source} import {names}"


def unit_of(module: str) -> str:
    """The unit of an absolute module name: ``monitorgp.sim.world`` → ``sim``; the root → ``monitorgp``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "monitorgp"


def module_name(path: Path, root: Path = SRC) -> tuple[str, bool]:
    """Absolute module name of a file under ``root`` (src/monitorgp), and whether it is a package."""
    parts = ("monitorgp", *path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        return ".".join(parts[:-1]), True
    return ".".join(parts), False


def imports(source: str, module: str, is_package: bool, path: str = "") -> list[Import]:
    """Every import of a monitorgp module in ``source`` (the text of ``module``), resolved to absolute names."""
    package = module.split(".") if is_package else module.split(".")[:-1]
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target == "monitorgp" or target.startswith("monitorgp."):
                found.append(Import(path, node.lineno, target, tuple(a.name for a in node.names)))
        elif isinstance(node, ast.Import):
            found.extend(Import(path, node.lineno, a.name, ()) for a in node.names
                         if a.name == "monitorgp" or a.name.startswith("monitorgp."))
    return found


def interface(unit: str) -> set[str] | None:
    """The names in a unit's ``__all__`` (None: it declares none), read from the source."""
    if unit == "monitorgp":
        path = SRC / "__init__.py"
    elif (SRC / unit).is_dir():
        path = SRC / unit / "__init__.py"
    else:
        path = SRC / f"{unit}.py"
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "__all__" for t in node.targets):
            return set(ast.literal_eval(node.value))
    return None


def units() -> list[str]:
    found = ["monitorgp"]
    found += sorted(p.name for p in SRC.iterdir() if (p / "__init__.py").exists())
    found += sorted(p.stem for p in SRC.glob("*.py") if p.name != "__init__.py")
    return found


def private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def interface_problems(found: Import, importer: str) -> list[str]:
    """Why an import from another unit breaks the interface rule ([] if it does not)."""
    target = unit_of(found.source)
    if target == importer:
        return []
    exported = interface(target) or set()
    problems = []
    if found.source != ("monitorgp" if target == "monitorgp" else f"monitorgp.{target}"):
        problems.append(f"goes through {found.source}, not the package monitorgp.{target}")
    if not found.names:
        return problems
    for name in found.names:
        if private(name):
            problems.append(f"imports the private name {name}")
        elif target == "monitorgp" and name in units():
            continue  # a whole unit: ``from .. import strategies``
        elif name not in exported:
            problems.append(f"imports {name}, which monitorgp{'' if target == 'monitorgp' else '.' + target} "
                            f"does not export (__all__)")
    return problems


def layer_problem(found: Import, importer: str) -> str | None:
    targets = {unit_of(found.source)}
    if unit_of(found.source) == "monitorgp":  # ``from .. import strategies`` imports the unit strategies
        targets |= {name for name in found.names if name in units()}
    for target in targets - {importer}:
        if LAYERS.index(target) > LAYERS.index(importer):
            return f"{importer} imports the higher layer {target}"
    return None


def source_files() -> list[tuple[Path, str, str, bool]]:
    out = []
    for path in sorted(SRC.rglob("*.py")):
        module, is_package = module_name(path)
        out.append((path, path.relative_to(SRC).as_posix(), module, is_package))
    return out


def all_imports() -> list[tuple[Import, str]]:
    return [(found, unit_of(module))
            for path, rel, module, is_package in source_files()
            for found in imports(path.read_text(), module, is_package, rel)]


# ----------------------------------------------------------------------------- the rules


def test_every_unit_has_a_place_in_the_layers_and_declares_its_interface():
    assert sorted(units()) == sorted(LAYERS)
    undeclared = [u for u in units() if u != "__main__" and interface(u) is None]
    assert undeclared == []


def test_imports_point_down_the_layers():
    upward = [f"{found}: {problem}" for found, importer in all_imports()
              if (problem := layer_problem(found, importer)) is not None]
    assert upward == []


def test_packages_import_each_other_only_through_their_interfaces():
    broken = [f"{found}: {'; '.join(problems)}" for found, importer in all_imports()
              if (found.path, found.source) not in KNOWN_EXCEPTIONS
              and (problems := interface_problems(found, importer))]
    assert broken == []


def test_every_known_exception_is_still_needed():
    # When the import is fixed, its entry goes: the list only shrinks.
    live = {(found.path, found.source) for found, importer in all_imports() if interface_problems(found, importer)}
    assert KNOWN_EXCEPTIONS - live == set()


@pytest.mark.parametrize("unit", [u for u in LAYERS if u != "__main__"])
def test_every_exported_name_exists(unit):
    module = importlib.import_module("monitorgp" if unit == "monitorgp" else f"monitorgp.{unit}")
    for name in sorted(interface(unit) or ()):
        if not hasattr(module, name):  # a public module may be imported only on use
            importlib.import_module(f"{module.__name__}.{name}")


# ----------------------------------------------------------------------------- the checks can fail


BAD = """
from ..sim.world import check_table_size
from ..sim import _measure_dict, kernel, trace
from ..yardsticks import moves
from .. import strategies, __version__
import monitorgp.sim.world
from . import atlas

def later():
    from ..report import write_report
    from ..studies.margin import share_of_margin
"""


def test_the_checks_see_each_kind_of_bad_import():
    found = imports(BAD, "monitorgp.studies.bad", False, "studies/bad.py")
    assert [f.source for f in found] == ["monitorgp.sim.world", "monitorgp.sim", "monitorgp.yardsticks", "monitorgp",
                                         "monitorgp.sim.world", "monitorgp.studies", "monitorgp.report",
                                         "monitorgp.studies.margin"]
    via_world = ["goes through monitorgp.sim.world, not the package monitorgp.sim"]
    assert [interface_problems(f, "studies") for f in found] == [
        via_world,
        ["imports the private name _measure_dict"],  # kernel (a listed public module) and trace are exported
        ["imports moves, which monitorgp.yardsticks does not export (__all__)"],
        [],  # a whole unit, and the root's __version__
        via_world,  # import monitorgp.sim.world
        [],  # its own unit
        [],  # write_report is exported, but see the layers
        [],  # its own unit, through a submodule
    ]
    assert [layer_problem(f, "studies") for f in found] == [None] * 6 + ["studies imports the higher layer report", None]
    # An unexported name also fails when it comes through its package, and a private one even when listed.
    assert interface_problems(Import("x.py", 1, "monitorgp.sim", ("MEASURE_NAMES", "M_FITNESS")), "studies") == [
        "imports M_FITNESS, which monitorgp.sim does not export (__all__)"]
    assert private("_measure_dict") and not private("__version__") and not private("kernel")
