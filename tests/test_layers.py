"""The layers run one way: the physics (ski_fmu) imports neither the harness nor the FMI plumbing
(fmu_src) nor numba (the test oracles' dependency), and no module imports another's private
names."""
import ast
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ski_fmu", "harness", "fmu_src")
# what importing the physics must not load: the layers above it, numba, the tests' oracles
ABOVE_THE_PHYSICS = ("harness", "fmu_src", "numba", "oracles")
# (file, module, name) pairs excused from the private-name rule: none
ALLOWED: set = set()

IMPORT_ONE_BY_ONE = """
import importlib, json, sys
above = {above!r}
loaded, found = set(), {{}}
for name in {modules!r}:
    importlib.import_module(name)
    new = {{m.split(".")[0] for m in sys.modules}} & set(above) - loaded
    loaded |= new
    if new:
        found[name] = sorted(new)
print(json.dumps(found))
"""


def physics_modules() -> list:
    """``ski_fmu`` and every module of it (its files: a new module is covered without a list)."""
    names = ["ski_fmu"]
    for path in sorted((ROOT / "ski_fmu").rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return list(dict.fromkeys(names))


def test_importing_the_physics_loads_no_harness_fmu_src_or_numba():
    """In a fresh interpreter, ``ski_fmu`` and then each of its modules one by one: none loads a
    module of harness, fmu_src, numba or the oracles (a module a later import would load is
    charged to the first module that loads it)."""
    modules = physics_modules()
    assert {"ski_fmu.contact", "ski_fmu.engine", "ski_fmu.sledge", "ski_fmu.surface",
            "ski_fmu.bench"} <= set(modules)
    code = IMPORT_ONE_BY_ONE.format(above=ABOVE_THE_PHYSICS, modules=modules)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == {}


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(dotted: str) -> bool:
    """Whether ``dotted`` names a module or package of this repository."""
    base = ROOT.joinpath(*dotted.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_imports(path: Path) -> list:
    """Where the module at ``path`` uses another module's private name: ``from a.b import _x``
    (but ``from . import _sub``, a private submodule of its own package, is its own), an import
    from a private module of another package (``from a._b import x``), or ``mod._x`` on a module
    of this repository it imported."""
    rel = path.relative_to(ROOT).as_posix()
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    tree = ast.parse(path.read_text(), filename=rel)
    found, modules = [], set()                     # names bound to this repository's modules

    def check_module(dotted, line):
        parts = dotted.split(".")
        own = dotted == package or dotted.startswith(package + ".")
        if any(_private(p) for p in parts) and not own:
            found.append(f"{rel}:{line}: imports from the private module {dotted}")

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] in PACKAGES:
                    check_module(alias.name, node.lineno)
                    modules.add(alias.asname or alias.name.split(".")[0])
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            if source.split(".")[0] not in PACKAGES:
                continue
            check_module(source, node.lineno)
            for alias in node.names:
                sub = f"{source}.{alias.name}"
                if _is_module(sub):                # a submodule, not a name of a module
                    check_module(sub, node.lineno)
                    modules.add(alias.asname or alias.name)
                elif _private(alias.name) and (rel, source, alias.name) not in ALLOWED:
                    found.append(f"{rel}:{node.lineno}: from {source} import {alias.name}")
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id in modules and _private(node.attr)):
            found.append(f"{rel}:{node.lineno}: {node.value.id}.{node.attr}")
    return found


def test_no_module_imports_another_modules_private_names():
    files = [p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))]
    assert len(files) > 40
    found = [f for p in files for f in private_imports(p)]
    assert found == []


def test_the_private_import_check_finds_what_it_should(tmp_path, monkeypatch):
    """The check of the test above, on a made-up module of harness: each kind of use is found,
    a private submodule of its own package is not."""
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "harness" / "_own.py").write_text("")
    (tmp_path / "ski_fmu" / "_kernel.py").write_text("")
    (tmp_path / "ski_fmu" / "surface.py").write_text("")
    src = tmp_path / "harness" / "user.py"
    src.write_text("from . import _own\nfrom ._own import thing\nfrom ski_fmu.surface import _frames\n"
                   "from ski_fmu._kernel import ERR\nfrom ski_fmu import surface as s\n"
                   "import ski_fmu._kernel\nx = s._frames\n")
    found = [f.split(": ", 1)[1] for f in private_imports(src)]
    assert found == ["from ski_fmu.surface import _frames",
                     "imports from the private module ski_fmu._kernel",
                     "imports from the private module ski_fmu._kernel", "s._frames"]
