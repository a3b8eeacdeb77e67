"""The diagnosis is a package of its steps, readable top to bottom: no function longer than 80
lines, no module longer than 400, and each step imports only the steps before it (the order the
method runs, harness/diagnosis/__init__.py)."""
import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "harness" / "diagnosis"
STEPS = ("settings", "observations", "model", "where", "screening", "evidence", "signatures",
         "selection", "document", "method", "report")
MAX_FUNCTION_LINES = 80
MAX_MODULE_LINES = 400


def _modules():
    return sorted(PACKAGE.glob("*.py"))


def test_every_module_of_the_package_is_a_step_in_order():
    assert {p.stem for p in _modules()} == set(STEPS) | {"__init__"}


@pytest.mark.parametrize("path", _modules(), ids=lambda p: p.name)
def test_no_function_is_longer_than_80_lines_and_no_module_than_400(path):
    text = path.read_text()
    assert len(text.splitlines()) <= MAX_MODULE_LINES, path.name
    long = [(node.name, node.end_lineno - node.lineno + 1) for node in ast.walk(ast.parse(text))
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES]
    assert not long, f"{path.name}: {long}"


@pytest.mark.parametrize("step", STEPS)
def test_a_step_imports_only_the_steps_before_it(step):
    tree = ast.parse((PACKAGE / f"{step}.py").read_text())
    imported = {node.module.split(".")[0] for node in ast.walk(tree)
                if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module}
    imported |= {alias.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                 and node.level == 1 and node.module is None for alias in node.names}
    earlier = set(STEPS[:STEPS.index(step)])
    assert imported <= earlier, f"{step} imports {sorted(imported - earlier)}, not an earlier step"
