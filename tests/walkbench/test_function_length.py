"""No function of the installed package runs over 60 lines, its compiled kernels aside: a longer one
is split into named stages. The perf scripts (``benchmarks/perf/``) are not part of the package."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: The package's source folders (walkbench/ links the others in: each file is read once).
PACKAGE = ("simulation", "estimators", "benchmarks/harness", "benchmarks/report", "walkbench")
LIMIT = 60


def _compiled(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    """Whether numba compiles the function (``@njit`` or ``@njit(...)``): a kernel, one loop for speed."""
    for decorator in node.decorator_list:
        target = decorator.func if isinstance(decorator, ast.Call) else decorator
        if isinstance(target, ast.Name) and target.id == "njit":
            return True
    return False


def _long_functions(source: str) -> list[tuple[str, int, int]]:
    """Each function of ``source`` over ``LIMIT`` lines that numba does not compile: name, line, length."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not _compiled(node):
            length = node.end_lineno - node.lineno + 1
            if length > LIMIT:
                found.append((node.name, node.lineno, length))
    return found


def test_no_function_of_the_package_is_over_60_lines():
    files = sorted({p.resolve() for folder in PACKAGE for p in (ROOT / folder).glob("**/*.py")})
    assert len(files) > 100, "the package's modules were not found"
    long = [
        f"{path.relative_to(ROOT)}:{line} {name} ({length} lines)"
        for path in files
        for name, line, length in _long_functions(path.read_text())
    ]
    assert not long, f"split these into named stages: {long}"


def test_the_check_finds_a_long_function_and_spares_a_compiled_kernel():
    body = "\n".join(f"    x{i} = {i}" for i in range(LIMIT))
    source = f"def long():\n{body}\n\n\ndef short():\n    return 1\n\n\n@njit(cache=True)\ndef kernel():\n{body}\n"
    assert _long_functions(source) == [("long", 1, LIMIT + 1)]
