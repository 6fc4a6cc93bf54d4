"""scripts/import_cycles.py (run by `make lint`): this tree has no import cycle, and the check finds one,
a lazy import inside a function included, while an import under `if TYPE_CHECKING:` is not one."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _script():
    spec = importlib.util.spec_from_file_location("import_cycles", ROOT / "scripts" / "import_cycles.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _tree(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        f = root / "cli" / "src" / "cerebra" / "cli" / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    return root


def test_the_tree_has_no_import_cycle(capsys):
    assert _script().main(["x", str(ROOT)]) == 0, capsys.readouterr().err


def test_a_lazy_import_cycle_is_found_and_named(tmp_path, capsys):
    root = _tree(tmp_path, {"__init__.py": "", "a.py": "from cerebra.cli.b import f\n",
                            "b.py": "def f():\n    from . import a\n"})
    assert _script().main(["x", str(root)]) == 1
    assert "import cycle: cerebra.cli.a <-> cerebra.cli.b" in capsys.readouterr().err


def test_a_type_checking_import_is_no_cycle(tmp_path):
    root = _tree(tmp_path, {"__init__.py": "", "a.py": "from cerebra.cli.b import f\n",
                            "b.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from cerebra.cli import a\n"
                                    "def f():\n    pass\n"})
    assert _script().main(["x", str(root)]) == 0
