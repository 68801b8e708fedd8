"""The package's layer order, as declared in docs/architecture.md, holds.

Every module of ``python/nimscore`` is parsed (not imported) and every import
it makes, at the top or inside a function, is checked: a module may import
from its own layer or a lower one, never from a higher one. The order is read
from the table in ``docs/architecture.md``, so the document and the check
cannot drift apart.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "python" / "nimscore"
DOC = ROOT / "docs" / "architecture.md"


def declared_layers() -> dict[str, int]:
    """Module prefix -> layer number, from the doc's ``| layer | modules |`` table."""
    layers: dict[str, int] = {}
    in_table = False
    for line in DOC.read_text(encoding="utf-8").splitlines():
        if line.startswith("<!-- layers -->"):
            in_table = True
            continue
        if line.startswith("<!-- /layers -->"):
            break
        m = re.match(r"^\|\s*(\d+)\s*\|\s*([^|]+)\|", line)
        if in_table and m:
            for name in re.findall(r"`([\w.]+)`", m.group(2)):
                layers[name] = int(m.group(1))
    return layers


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def layer_of(module: str, layers: dict[str, int]) -> int:
    """The layer of the longest declared prefix of ``module``."""
    if module == "nimscore":
        return layers["nimscore"]
    parts = module.split(".")
    for n in range(len(parts), 1, -1):
        prefix = ".".join(parts[:n])
        if prefix in layers:
            return layers[prefix]
    raise KeyError(module)


def imports_of(path: Path, module: str | None = None) -> list[tuple[int, str]]:
    """(line, imported module) for every nimscore import in ``path``, lazy ones too.

    ``from X import name`` counts as an import of ``X.name`` when that is a
    module or package of nimscore, else of ``X``.
    """
    module = module or module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: list[tuple[int, str]] = []
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.startswith("nimscore")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not (target == "nimscore" or target.startswith("nimscore.")):
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                where = PACKAGE.parent / Path(*sub.split("."))
                # A module, a package, or the extension (seen by its stub).
                is_module = any(where.with_suffix(s).exists() for s in (".py", ".pyi"))
                found.append((node.lineno, sub if is_module or where.is_dir() else target))
    return found


def modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def test_the_doc_declares_an_order() -> None:
    layers = declared_layers()
    assert len(set(layers.values())) >= 6, layers
    assert layers["nimscore.errors"] < layers["nimscore.echo"] < layers["nimscore.devices"]
    assert layers["nimscore.survey"] < layers["nimscore.sim"] < layers["nimscore.cli"]
    assert layers["nimscore.evidence"] == layers["nimscore.cli"]  # the report sits at the top


def test_every_module_has_a_layer() -> None:
    layers = declared_layers()
    missing = [module_name(p) for p in modules() if _no_layer(module_name(p), layers)]
    assert not missing, f"modules without a declared layer: {missing}"


def _no_layer(module: str, layers: dict[str, int]) -> bool:
    try:
        layer_of(module, layers)
    except KeyError:
        return True
    return False


@pytest.mark.parametrize("path", modules(), ids=lambda p: module_name(p))
def test_no_upward_import(path: Path) -> None:
    layers = declared_layers()
    me = module_name(path)
    mine = layer_of(me, layers)
    upward = [
        f"line {line}: {target} (layer {layer_of(target, layers)})"
        for line, target in imports_of(path)
        if layer_of(target, layers) > mine
    ]
    assert not upward, f"{me} (layer {mine}) imports upward: {upward}"


def test_the_checker_sees_lazy_and_relative_imports(tmp_path: Path) -> None:
    """The parser catches an import inside a function, written relatively."""
    src = "def f():\n    from ..sim import world\n    return world\n"
    probe = tmp_path / "probe.py"
    probe.write_text(src, encoding="utf-8")
    assert (2, "nimscore.sim.world") in imports_of(probe, "nimscore.semantic.probe")
    layers = declared_layers()
    assert layer_of("nimscore.sim.world", layers) > layer_of("nimscore.semantic.probe", layers)


def test_semantic_imports_no_simulator_and_no_survey() -> None:
    """Issue 14: the bed's reading imports nothing from ``nimscore.sim`` or ``nimscore.survey``.

    The layer order implies it (semantic sits below both); this says it outright,
    so that moving a layer in the doc cannot quietly allow it.
    """
    semantic = [p for p in modules() if module_name(p).startswith("nimscore.semantic")]
    assert len(semantic) >= 5, semantic
    banned = ("nimscore.sim", "nimscore.survey")
    found = [
        f"{module_name(p)} line {line}: {target}"
        for p in semantic
        for line, target in imports_of(p)
        if any(target == b or target.startswith(b + ".") for b in banned)
    ]
    assert not found, found


def test_the_semantic_check_sees_a_lazy_survey_import(tmp_path: Path) -> None:
    """The check above would catch ``from ..survey import depth`` inside a function."""
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from ..survey import depth\n    return depth\n", "utf-8")
    assert (2, "nimscore.survey.depth") in imports_of(probe, "nimscore.semantic.probe")
