"""The rooms' import rules (README "Architecture"): data flows soil → sim → … → mission → tune,
never back; plan stands alone; no room imports the CLI. Read from the source with `ast`."""
import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "iartec_jax"
SHARED = {"io", "batching", "cluster", "compile_cache", "xla_options"}
ALLOWED = {
    "soil": {"soil"},
    "sim": {"sim", "soil"},
    "classify": {"classify"},
    "vision": {"vision", "classify"},
    "plan": {"plan"},
    "mission": {"mission", "soil", "sim", "classify", "vision", "plan"},
    "tune": {"tune", "mission", "soil", "sim", "classify", "vision", "plan"},
    "cli": {"cli", "tune", "mission", "soil", "sim", "classify", "vision", "plan"},
}


def _imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
            [node.module] if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 else []
        for n in names:
            if n.startswith("iartec_jax."):
                yield node.lineno, n.split(".")[1]


def test_rooms_import_only_downstream():
    assert set(ALLOWED) == {p.parent.name for p in PKG.glob("*/__init__.py")}    # every room has its rule
    bad = []
    for room, ok in ALLOWED.items():
        for f in sorted((PKG / room).glob("*.py")):
            for line, target in _imports(f):
                if target not in ok | SHARED:
                    bad.append(f"{f.relative_to(PKG.parent)}:{line} imports iartec_jax.{target}")
    assert not bad, "\n".join(bad)


def test_shared_modules_import_no_room():
    for name in SHARED:
        assert not list(_imports(PKG / f"{name}.py")), name
