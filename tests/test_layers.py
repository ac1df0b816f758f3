"""The package imports only downward: each module may import its own layer
and the layers below it, never one above (read from the source with ast)."""

import ast
from pathlib import Path

import ovgjax

# Bottom to top; packages on one line are one layer and do not import each other.
LAYERS = [
    ("files",),
    ("config", "data", "progress", "benchmark", "geometry"),
    ("kernels", "model"),
    ("scene",),
    ("sim",),
    ("rollout",),
    ("ovg",),
    ("perception",),
    ("nav",),
    ("viz",),
    ("dataset", "eval"),
    ("train",),
    ("testing",),
    ("checks",),
    ("bench",),
    ("cli",),
]
LEVEL = {name: i for i, names in enumerate(LAYERS) for name in names}
ROOT = Path(ovgjax.__file__).parent


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, ovgjax package) of every import in ``path``, at any depth."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names if node.module == "ovgjax"]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "ovgjax" and len(parts) > 1:
                found.append((node.lineno, parts[1]))
    return found


def _package(path: Path) -> str:
    return path.relative_to(ROOT).parts[0].removesuffix(".py")


def test_every_package_has_a_layer():
    packages = {_package(p) for p in ROOT.rglob("*.py") if p.name != "__init__.py" or p.parent != ROOT}
    assert packages <= set(LEVEL), f"place {sorted(packages - set(LEVEL))} in LAYERS"


def test_no_import_goes_up_a_layer():
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        if path.parent == ROOT and path.name == "__init__.py":
            continue
        own = _package(path)
        for line, target in _imports(path):
            if target == own or target not in LEVEL:
                continue
            if LEVEL[target] > LEVEL[own] or (LEVEL[target] == LEVEL[own]):
                bad.append(f"{path.relative_to(ROOT.parent)}:{line} ({own}) imports ovgjax.{target}")
    assert not bad, "imports that go up (or across) a layer:\n" + "\n".join(bad)


def test_the_checker_sees_an_upward_import(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from ovgjax.cli.eval import evaluate_command\n")
    assert _imports(probe) == [(2, "cli")]


def test_the_readmes_layer_table_is_this_list():
    """The README's table of layers names the same packages, layer by layer."""
    import re

    text = (ROOT.parent / "README.md").read_text()
    rows = re.findall(r"^\| (\d+) \| (.+?) \| .+ \|$", text.split("## Layers", 1)[1].split("\n## ", 1)[0], re.M)
    table = [tuple(name.split(".")[-1] for name in re.findall(r"`([a-z.]+)`", names)) for _, names in rows]
    assert [int(i) for i, _ in rows] == list(range(len(rows)))
    assert [set(t) for t in table] == [set(names) for names in LAYERS]


def test_no_module_is_reached_by_a_name_built_at_run_time():
    """Every dependency is an import statement that the layer test reads:
    nothing in the package imports a module by a name built at run time
    (``ovgjax bench NAME`` and the subcommands import theirs in the open)."""
    hidden = ("import_module", "__import__", "spec_from_file_location", "run_module", "run_path")
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Call):
                name = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
                if name in hidden:
                    bad.append(f"{path.relative_to(ROOT.parent)}:{node.lineno} {name}")
    assert not bad, "imports hidden from the import graph:\n" + "\n".join(bad)


def test_every_listed_bench_has_its_main():
    import pytest

    from ovgjax.bench import BENCHES, main_of

    for name in BENCHES:
        assert main_of(name).__module__ == f"ovgjax.bench.{name}"
    with pytest.raises(KeyError, match="no benchmark 'nope'"):
        main_of("nope")
