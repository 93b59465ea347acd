"""The import direction between the layers, read from the source (no imports run).

- notebooks and benchmarks use only public names of `jaxgear` and `identification`;
- `jaxgear` never imports `identification` at module level (the CLI's ``fit``
  subcommand finds it inside a function, so the core installs and runs without it);
- `identification` uses only `jaxgear`'s public names;
- `jaxgear/__init__.py` re-exports under the defining names.

A private name is any dotted part that starts with one underscore (``jaxgear._simulate``,
``jaxgear.cli._say``), whether imported (``from jaxgear._x import y``, ``import
jaxgear._x``, ``from jaxgear.cli import _y``) or reached as an attribute of the package
(``jg._simulate.run``, ``identification._plot``). Dunders (``__version__``) are public.
"""

from __future__ import annotations

import ast
import json
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("jaxgear", "identification")

# Files still allowed to use private names, each with the reason. Remove an entry once
# its file is on the public API (the test does not fail on a stale entry, so that
# whoever fixes a file is not blocked on this list).
ALLOWED_PRIVATE = {
    # times the dataset pipeline's stages one by one (`_Program.compile/compute`,
    # `_create_store`): no public API exposes them
    "benchmarks/dataset.py",
}

# `identification` modules still reaching into private `jaxgear` names (none: the CLI's rig
# options are public as `jaxgear.cli.add_rig_options` / `build_rig`).
ALLOWED_IDENTIFICATION: set[str] = set()

# names exported under another name before the rule "no renames on export" (kept: users
# and tests call them)
LEGACY_RENAMES = {
    ("KINDS", "FAULT_KINDS"),
    ("combine", "combine_faults"),
    ("example_spec", "example_dataset_spec"),
    ("load_spec", "load_dataset_spec"),
    ("parse_spec", "parse_dataset_spec"),
    ("load", "load_recording"),
}


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _is_module(dotted: str) -> bool:
    """``dotted`` (e.g. ``jaxgear.cli``) names a module or package of this repository."""
    p = REPO.joinpath(*dotted.split("."))
    return p.with_suffix(".py").is_file() or (p / "__init__.py").is_file()


def private_uses(tree: ast.AST, packages=PACKAGES) -> list[str]:
    """Private names of ``packages`` that ``tree`` imports or reaches, as
    ``"line N: text"``."""
    found = []
    aliases: set[str] = set()  # local names bound to a module of ``packages``
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] in packages:
                    if any(_private(p) for p in parts):
                        found.append(f"line {node.lineno}: import {a.name}")
                    aliases.add(a.asname or parts[0])
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            parts = node.module.split(".")
            if parts[0] not in packages:
                continue
            if any(_private(p) for p in parts):
                found.append(f"line {node.lineno}: from {node.module} import ...")
                continue
            for a in node.names:
                if _private(a.name):
                    found.append(f"line {node.lineno}: from {node.module} import {a.name}")
                elif _is_module(f"{node.module}.{a.name}"):
                    aliases.add(a.asname or a.name)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            base = node.value
            while isinstance(base, ast.Attribute):
                base = base.value
            if isinstance(base, ast.Name) and base.id in aliases:
                found.append(f"line {node.lineno}: {ast.unparse(node)}")
    return sorted(set(found), key=lambda f: (int(f.split(":")[0].split()[1]), f))


def _notebook_tree(path: pathlib.Path) -> ast.Module:
    """The code cells of a notebook as one module (IPython magics and shell lines dropped)."""
    cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
    code = []
    for c in cells:
        if c["cell_type"] == "code":
            src = "".join(c["source"])
            code.append("\n".join(ln for ln in src.splitlines() if ln.lstrip()[:1] not in "%!"))
    return ast.parse("\n\n".join(code), filename=str(path))


def _user_files() -> list[pathlib.Path]:
    return sorted(REPO.glob("benchmarks/*.py")) + sorted(REPO.glob("notebooks/*.ipynb"))


def _rel(p: pathlib.Path) -> str:
    return p.relative_to(REPO).as_posix()


def test_the_checker_finds_every_form():
    src = """
import jaxgear as jg
import jaxgear._sim.simulate
import identification as idf
from jaxgear._params import set_path
from jaxgear import _xla
from jaxgear.cli import _say, main
from identification._plot import plot_fit
from jaxgear import cli as c
x = jg._simulate.run
y = idf._excite.with_excitation
z = c._build_rig
ok = (jg.__version__, jg.trajectory, main, other._private)
"""
    lines = {int(f.split(":")[0].split()[1]) for f in private_uses(ast.parse(src))}
    assert lines == {3, 5, 6, 7, 8, 10, 11, 12}
    assert private_uses(ast.parse("import jaxgear as jg\njg.simulate(jg.rig())\n")) == []


@pytest.mark.parametrize("path", _user_files(), ids=_rel)
def test_notebooks_and_benchmarks_use_public_names(path):
    tree = _notebook_tree(path) if path.suffix == ".ipynb" else ast.parse(path.read_text())
    found = private_uses(tree)
    if _rel(path) in ALLOWED_PRIVATE:
        pytest.skip(f"allowlisted in tests/test_layering.py ({len(found)} private uses)")
    assert not found, f"{_rel(path)} uses private names: " + "; ".join(found)


# jaxgear's layers, lowest first (ARCHITECTURE.md), by the first part of a module's path
# under jaxgear/ (a subpackage, or a top-level module): a module imports only from its
# own layer or the ones before it.
LAYERS = (
    ("_errors", "_xla"),  # the error hierarchy; XLA flags (set before JAX computes)
    ("_physics",),  # element laws: geometry, kinematics, contact, slip, faults, mesh
    ("_model",),  # components, the rig, the compiled model
    ("_sim",),  # solver, plan, equilibrium, trajectory, simulate, batches
    ("_params", "rigs"),  # dotted paths, TOML, provenance; the rig registry
    ("diagnostics", "dataset"),  # signal processing and verdicts; Monte-Carlo datasets
    ("testing",),  # the NumPy/SciPy test oracle
    ("cli", "__init__"),  # entry points
)  # fmt: skip


def _layer_key(path: pathlib.Path) -> str:
    """``jaxgear/_physics/faults.py`` -> ``_physics``; ``jaxgear/_params.py`` -> ``_params``."""
    rel = path.relative_to(REPO / "jaxgear").with_suffix("").parts
    return rel[0]


def _imported_keys(path: pathlib.Path):
    """(line, layer key) of every jaxgear module that ``path`` imports, anywhere in it."""
    here = list(path.relative_to(REPO).with_suffix("").parts)[:-1]  # its package
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - node.level + 1]
                parts = base + (node.module.split(".") if node.module else [])
                targets = [parts] if node.module else [parts + [a.name] for a in node.names]
            else:
                targets = [node.module.split(".")] if node.module else []
        elif isinstance(node, ast.Import):
            targets = [a.name.split(".") for a in node.names]
        else:
            continue
        for t in targets:
            if t[0] == "jaxgear" and len(t) > 1:
                yield node.lineno, t[1]


def test_the_layer_walker_resolves_relative_imports(tmp_path):
    keys = dict(_imported_keys(REPO / "jaxgear" / "_sim" / "simulate.py"))
    assert "_model" in set(keys.values()) and "_physics" in set(keys.values())


def test_jaxgear_layers_import_downwards():
    layer = {m: i for i, names in enumerate(LAYERS) for m in names}
    bad, unknown = [], set()
    for path in sorted(REPO.glob("jaxgear/**/*.py")):
        me = _layer_key(path)
        if me not in layer:
            unknown.add(me)
            continue
        for line, dep in _imported_keys(path):
            if dep in layer and layer[dep] > layer[me]:
                bad.append(f"{_rel(path)} -> {dep} (line {line})")
            elif dep not in layer:
                unknown.add(dep)
    assert not unknown, f"modules in no layer (add them to LAYERS): {sorted(unknown)}"
    assert not bad, "imports against the layer order: " + "; ".join(bad)


def _module_level_imports(tree: ast.Module):
    """Import statements executed when the module is imported (not inside a function)."""
    todo = list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        todo.extend(ast.iter_child_nodes(node))


@pytest.mark.parametrize("path", sorted(REPO.glob("jaxgear/**/*.py")), ids=_rel)
def test_jaxgear_never_imports_identification_at_module_level(path):
    bad = []
    for node in _module_level_imports(ast.parse(path.read_text())):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module]
        if any(n and n.split(".")[0] == "identification" for n in names):
            bad.append(f"line {node.lineno}")
    assert not bad, f"{_rel(path)} imports identification at module level ({', '.join(bad)})"


@pytest.mark.parametrize("path", sorted(REPO.glob("identification/**/*.py")), ids=_rel)
def test_identification_uses_public_jaxgear_names(path):
    found = private_uses(ast.parse(path.read_text()), packages=("jaxgear",))
    if _rel(path) in ALLOWED_IDENTIFICATION:
        pytest.skip(f"allowlisted in tests/test_layering.py ({len(found)} private uses)")
    assert not found, f"{_rel(path)} uses private jaxgear names: " + "; ".join(found)


def test_exports_keep_their_defining_names():
    tree = ast.parse((REPO / "jaxgear" / "__init__.py").read_text())
    renamed = {
        (a.name, a.asname)
        for node in tree.body
        if isinstance(node, ast.ImportFrom) and node.level == 1
        for a in node.names
        if a.asname and a.asname != a.name
    }
    assert renamed <= LEGACY_RENAMES, f"renamed on export: {sorted(renamed - LEGACY_RENAMES)}"


def test_the_oracle_is_public_as_a_test_oracle():
    import jaxgear
    import jaxgear.testing as t

    for name in ("reference_model", "reference_solve", "reference_equilibrium", "fir_taps"):
        assert callable(getattr(t, name)), name
    assert "oracle" in t.__doc__
    assert not hasattr(jaxgear, "reference_solve")  # the library's namespace stays the model's


def test_the_core_does_not_import_the_dataset_extras():
    """`import jaxgear` and a CLI parser build leave zarr, xarray and dask unimported
    (they are the ``jaxgear[dataset]`` extra); a missing one is a one-line error."""
    import subprocess
    import sys

    code = (
        "import sys, jaxgear, jaxgear.cli._main as m; m._parser(); "
        "print(sorted(k for k in ('zarr', 'xarray', 'distributed', 'dask') if k in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
    from jaxgear import JaxgearError
    from jaxgear.dataset._deps import require

    with pytest.raises(JaxgearError, match=r"pip install 'jaxgear\[dataset\]'"):
        require("zarr_not_installed_here")
