"""The CLI's modules depend only downward: __init__ → commands → study → store → common → inputs, interrupts.

A command module (one that registers commands) never imports another one, even inside a function,
so shared helpers have one home and no import circle can form again.
"""

from __future__ import annotations

import ast
from pathlib import Path

import monitorgp.cli

CLI = Path(monitorgp.cli.__file__).parent
#: Lower layers first; a module may import only modules of a strictly lower layer.
LAYERS = {"inputs": 0, "interrupts": 0, "common": 1, "store": 2, "study": 3}
COMMAND_LAYER, TOP_LAYER = 4, 5


def layer(module: str) -> int:
    if module == "__init__":
        return TOP_LAYER
    return LAYERS.get(module, COMMAND_LAYER)


def cli_imports(path: Path) -> set[str]:
    """The sibling CLI modules ``path`` imports, anywhere in the file."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module is None:
                found.update(alias.name for alias in node.names)
            else:
                found.add(node.module.split(".")[0])
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("monitorgp.cli."):
            found.add(node.module.split(".")[2])
    return found


def test_every_cli_module_imports_only_lower_layers():
    modules = {p.stem: p for p in CLI.glob("*.py")}
    assert {"inputs", "common", "store", "study", "experiments", "analysis", "yardsticks"} <= set(modules)
    upward = [(name, target) for name, path in modules.items() for target in cli_imports(path)
              if target in modules and layer(target) >= layer(name)]
    assert upward == []


def test_the_check_sees_an_upward_import(tmp_path):
    # The check itself must be able to fail: a function-level import of a sibling command module.
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from .experiments import DEFAULT_DB\n    from . import analysis\n")
    assert cli_imports(bad) == {"experiments", "analysis"}
    assert layer("experiments") >= layer("bad")
