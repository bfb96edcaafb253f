"""The house rules on imports: core is pure, service and training never import each other."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from graphs import cycle_in

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "service" / "ionet"
FORBIDDEN_IN_CORE = ("torch", "fastapi", "starlette", "uvicorn", "websockets", "prometheus_client")


def imported_modules(folder: Path) -> dict[Path, set[str]]:
    found: dict[Path, set[str]] = {}
    for path in folder.rglob("*.py"):
        names: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module)
        found[path] = names
    return found


def offenders(folder: Path, prefixes: tuple[str, ...]) -> list[str]:
    return [
        f"{path.relative_to(PKG)}: {name}"
        for path, names in imported_modules(folder).items()
        for name in names
        if name.split(".")[0] in prefixes or name.startswith(prefixes)
    ]


def test_core_imports_no_web_framework_and_no_torch() -> None:
    assert offenders(PKG / "core", FORBIDDEN_IN_CORE) == []
    modules = sorted(
        "ionet.core." + ".".join(p.relative_to(PKG / "core").with_suffix("").parts)
        for p in (PKG / "core").rglob("*.py")
        if p.name != "__init__.py"
    )
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        f"print(sorted(m for m in sys.modules if m.split('.')[0] in {FORBIDDEN_IN_CORE!r}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_service_and_training_never_import_each_other() -> None:
    if (PKG / "api").exists():
        assert offenders(PKG / "api", ("ionet.training", "torch")) == []
    if (PKG / "training").exists():
        assert offenders(PKG / "training", ("ionet.api",)) == []


# Inside api/: the modules that translate HTTP and WebSocket, and what they stand on.
TRANSPORTS = (
    "ionet.api.stream",
    "ionet.api.rest",
    "ionet.api.ingest",
    "ionet.api.devices",
    "ionet.api.app",
    "ionet.api.page",
    "ionet.api.serve_command",
)
BELOW_TRANSPORTS = (
    "service.py",
    "stream_face.py",
    "sessions",
    "wire",
    "batching",
    "jobs",
    "errors.py",
    "drops.py",
)


def test_nothing_below_a_transport_imports_one() -> None:
    api = PKG / "api"
    every = imported_modules(api)
    below = [p for p in every if p.relative_to(api).parts[0] in BELOW_TRANSPORTS]
    assert {p.relative_to(api).parts[0] for p in below} == set(BELOW_TRANSPORTS)
    bad = [
        f"{p.relative_to(PKG)}: {m}" for p in below for m in every[p] if m.startswith(TRANSPORTS)
    ]
    assert bad == []


def test_the_python_client_needs_only_websockets_httpx_and_the_standard_library() -> None:
    client = ROOT / "clients" / "python" / "ionet_client"
    allowed = {"ionet_client", "websockets", "httpx", "__future__", *sys.stdlib_module_names}
    used = {name.split(".")[0] for names in imported_modules(client).values() for name in names}
    assert used - allowed == set()


def _module_files() -> dict[str, Path]:
    """Every module of the ionet package and of benchmarks/, by dotted name."""
    out = {}
    for base, folder in ((ROOT / "service", PKG), (ROOT, ROOT / "benchmarks")):
        for path in folder.rglob("*.py"):
            parts = path.relative_to(base).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _type_only(tree: ast.Module) -> set[int]:
    """ids of the import nodes under `if TYPE_CHECKING:` (never run)."""
    return {
        id(node)
        for block in ast.walk(tree)
        if isinstance(block, ast.If) and ast.unparse(block.test).endswith("TYPE_CHECKING")
        for stmt in block.body
        for node in ast.walk(stmt)
    }


def import_graph() -> dict[str, set[str]]:
    """Module -> the modules of ionet and benchmarks it imports, anywhere in its file (lazy
    imports too), but under TYPE_CHECKING."""
    files = _module_files()

    def known(name: str) -> str | None:
        while name and name not in files:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for module, path in files.items():
        tree = ast.parse(path.read_text())
        skip, targets = _type_only(tree), set()
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                targets.update(known(a.name) for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                # `from pkg import sub` imports the submodule where there is one
                targets.update(known(f"{node.module}.{a.name}") for a in node.names)
        graph[module] = {t for t in targets if t is not None and t != module}
    return graph


def test_cycle_in_finds_a_ring() -> None:
    assert cycle_in({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert cycle_in({"a": {"b"}, "b": {"c"}}) is None  # "c" calls nothing: no entry needed
    assert cycle_in({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]


def test_no_module_imports_one_that_imports_it_benchmarks_included() -> None:
    graph = import_graph()
    assert "benchmarks.server" in graph and "ionet.core.tracker" in graph
    assert cycle_in(graph) is None
    # Nothing in the product imports the benchmarks.
    assert not [
        m
        for m, deps in graph.items()
        if m.startswith("ionet") and any(d.startswith("benchmarks") for d in deps)
    ]
