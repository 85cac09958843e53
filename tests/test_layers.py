"""The layers' import rules and the size of functions, read from the source (every import statement,
at module level or inside a function), so a new module cannot break them unnoticed."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("iiwa_env", "baselines")
MAX_FUNCTION_LINES = 70


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_module(name: str) -> bool:
    base = ROOT.joinpath(*name.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def _imports(path: Path) -> set[str]:
    """Every module `path` imports: `import a.b` gives a.b; `from a import b` gives a.b where b is a
    module of the project, else a; relative imports resolved against the file's package."""
    found: set[str] = set()
    package = _module_name(path) if path.name == "__init__.py" else _module_name(path).rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            for alias in node.names:
                candidate = f"{base}.{alias.name}"
                found.add(candidate if _is_module(candidate) else base)
    return found


def _sources(*folders: str) -> list[Path]:
    return sorted(p for folder in folders for p in (ROOT / folder).rglob("*.py"))


SOURCES = {_module_name(p): p for p in _sources(*PACKAGES)}
IMPORTS = {name: _imports(path) for name, path in SOURCES.items()}


def _violations(prefix: str, allowed: object) -> list[str]:
    return [
        f"{module} imports {target}"
        for module, targets in IMPORTS.items()
        if module == prefix or module.startswith(prefix + ".")
        for target in sorted(targets)
        if not allowed(target)
    ]


def _within(target: str, *roots: str) -> bool:
    return any(target == root or target.startswith(root + ".") for root in roots)


def test_the_sources_were_read():
    assert len(SOURCES) > 40 and sum(len(t) for t in IMPORTS.values()) > 200
    assert "baselines.control.controllers" in IMPORTS and "iiwa_env.robots.model" in IMPORTS


def test_iiwa_env_imports_nothing_from_baselines():
    assert _violations("iiwa_env", lambda t: not _within(t, "baselines")) == []


def test_control_knows_only_the_robot_model():
    """baselines.control: from iiwa_env only the robots, the scenes (pure data) and the shared argument checks;
    no gymnasium, no observation, no env."""

    def allowed(target: str) -> bool:
        if _within(target, "gymnasium", "gym"):
            return False
        if _within(target, "iiwa_env"):
            return _within(target, "iiwa_env.robots", "iiwa_env.scenes", "iiwa_env.validation")
        return not _within(target, "baselines") or _within(target, "baselines.control")

    assert _violations("baselines.control", allowed) == []


def test_evaluation_knows_no_learning():
    forbidden = ("baselines.learning", "stable_baselines3", "sb3_contrib", "torch")
    assert _violations("baselines.evaluation", lambda t: not _within(t, *forbidden)) == []


def test_a_script_imports_no_other_script_but_cli_common():
    scripts = {p.stem for p in _sources("scripts")}
    bad = [
        f"{path.name} imports {target}"
        for path in _sources("scripts")
        for target in sorted(_imports(path))
        if target.split(".")[0] in scripts - {"cli_common"}
    ]
    assert bad == []


def test_no_import_cycles():
    graph = {m: {t for t in targets if t in SOURCES} for m, targets in IMPORTS.items()}
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    cycles: list[list[str]] = []

    def visit(module: str, stack: list[str]) -> None:
        state[module] = 1
        for target in sorted(graph[module]):
            if state.get(target) == 1:
                cycles.append([*stack[stack.index(target) :], target])
            elif target not in state:
                visit(target, [*stack, target])
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    assert cycles == []


def test_the_import_reader_resolves_relative_and_deferred_imports(tmp_path, monkeypatch):
    """A reader that cannot see an edge finds no cycle: relative imports and imports inside functions count."""
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("from . import b\n")
    (package / "b.py").write_text("def f():\n    from pkg.a import x\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert _imports(package / "a.py") == {"pkg.b"}
    assert _imports(package / "b.py") == {"pkg.a"}


def _code_lines(function: ast.FunctionDef | ast.AsyncFunctionDef, lines: list[str]) -> int:
    body = function.body
    if (
        isinstance(body[0], ast.Expr)
        and isinstance(body[0].value, ast.Constant)
        and isinstance(body[0].value.value, str)
    ):
        body = body[1:]
    if not body:
        return 0
    numbers = range(body[0].lineno, body[-1].end_lineno + 1)
    return sum(1 for n in numbers if lines[n - 1].strip() and not lines[n - 1].strip().startswith("#"))


@pytest.mark.parametrize("folder", [*PACKAGES, "scripts"])
def test_no_function_is_longer_than_70_lines_of_code(folder):
    long = []
    for path in _sources(folder):
        text = path.read_text()
        lines = text.splitlines()
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                count = _code_lines(node, lines)
                if count > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({count} lines)")
    assert long == []


ENGINES = {"bullet": ("iiwa_env.engines.bullet", "pybullet"), "mujoco": ("iiwa_env.engines.mujoco_", "mujoco")}
"""Each engine's modules (by prefix) and the library it wraps."""


def test_an_engine_imports_no_other_engine():
    engine_modules = [m for m in IMPORTS if m.startswith("iiwa_env.engines.")]
    bad, seen = [], set()
    for engine, (prefix, _) in ENGINES.items():
        for module in (m for m in engine_modules if m.startswith(prefix)):
            seen.add(engine)
            for other, (other_prefix, library) in ENGINES.items():
                if other != engine:
                    bad += [f"{module} imports {t}" for t in IMPORTS[module] if t.startswith(other_prefix)]
                    bad += [f"{module} imports {t}" for t in IMPORTS[module] if _within(t, library)]
    assert seen == set(ENGINES) and bad == []


def test_policies_import_neither_evaluation_nor_learning():
    forbidden = ("baselines.evaluation", "baselines.learning", "stable_baselines3", "torch")
    assert _violations("baselines.policies", lambda t: not _within(t, *forbidden)) == []


def test_nothing_imports_the_benchmarks_but_the_benchmark_command():
    outside = [m for m in IMPORTS if not _within(m, "baselines.benchmarks")]
    bad = [f"{m} imports {t}" for m in outside for t in sorted(IMPORTS[m]) if _within(t, "baselines.benchmarks")]
    bad += [
        f"{path.name} imports {target}"
        for path in _sources("scripts")
        if path.name != "benchmark.py"
        for target in sorted(_imports(path))
        if _within(target, "baselines.benchmarks")
    ]
    assert any(m.startswith("baselines.benchmarks.") for m in IMPORTS) and bad == []


def test_the_robot_loop_knows_controllers_not_envs():
    """baselines.robot: the controllers of baselines.control and the arms and engines of iiwa_env; no env, no
    gymnasium, no policy bound to an env, no evaluation or learning."""

    def allowed(target: str) -> bool:
        if _within(target, "gymnasium", "gym", "iiwa_env.env", "iiwa_env.vector_env", "iiwa_env.parts"):
            return False
        return not _within(target, "baselines.policies", "baselines.evaluation", "baselines.learning")

    assert any(m.startswith("baselines.robot.") for m in IMPORTS) and _violations("baselines.robot", allowed) == []


def test_the_scenes_are_pure_data():
    """iiwa_env.scenes imports nothing of the project's but itself and no engine, so the laws may read it."""
    forbidden = ("pybullet", "mujoco", "pinocchio", "coal", "gymnasium", "baselines")

    def allowed(target: str) -> bool:
        if _within(target, *forbidden):
            return False
        return not _within(target, "iiwa_env") or _within(target, "iiwa_env.scenes")

    assert _violations("iiwa_env.scenes", allowed) == []
