"""The documentation as a product: the site builds with warnings as errors, every Python example in the README
and the docs runs, every shell command either runs or is named in docs/commands.txt (the ones that take
minutes), the README stays short, and no file of the project speaks of its own development history."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
COMMANDS_FILE = ROOT / "docs" / "commands.txt"
MAX_README_LINES = 250


def _blocks(path: Path, languages: tuple[str, ...]) -> list[str]:
    return [m.group(2) for m in re.finditer(r"```(\w+)\n(.*?)```", path.read_text(), re.S) if m.group(1) in languages]


def _commands(block: str) -> list[str]:
    """The commands of a shell block: continuation lines joined, comments after `#` dropped."""
    joined = block.replace("\\\n", " ")
    commands = []
    for line in joined.splitlines():
        command = re.sub(r"\s+#\s.*$", "", line).strip()
        if command and not command.startswith("#"):
            commands.append(re.sub(r"\s+", " ", command))
    return commands


def _exempt() -> set[str]:
    lines = COMMANDS_FILE.read_text().splitlines()
    return {re.sub(r"\s+", " ", line.strip()) for line in lines if line.strip() and not line.startswith("#")}


SHELL_COMMANDS = sorted({c for page in PAGES for block in _blocks(page, ("bash", "sh")) for c in _commands(block)})


def test_the_readme_is_short():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert 50 < len(lines) <= MAX_README_LINES


def test_the_site_builds_with_warnings_as_errors(tmp_path):
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "mkdocs",
            "build",
            "--strict",
            "-f",
            str(ROOT / "mkdocs.yml"),
            "-d",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    reference = (tmp_path / "reference" / "index.html").read_text()
    for name in ("IiwaReachEnv", "make_controller", "make_policy", "run_episode", "load_agent", "ObsLayout"):
        assert name in reference  # the API reference is generated from the docstrings
    assert "Keep a Changelog" in (tmp_path / "changelog" / "index.html").read_text()


@pytest.mark.parametrize("page", [p for p in PAGES if _blocks(p, ("python",))], ids=lambda p: p.name)
def test_every_python_example_runs(page, tmp_path):
    """A page's Python blocks run in order in one fresh interpreter, from an empty folder."""
    script = "\n\n".join(_blocks(page, ("python",)))
    (tmp_path / "example.py").write_text(script)
    done = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]


def test_the_exempt_commands_are_all_in_the_docs():
    """docs/commands.txt names only commands the docs show: an exemption cannot outlive its example."""
    assert _exempt() and _exempt() <= set(SHELL_COMMANDS)


@pytest.mark.parametrize("command", [c for c in SHELL_COMMANDS if c not in _exempt()])
def test_every_quick_shell_command_runs(command, tmp_path):
    """Run from a folder that holds the repository's scripts, models and hyperparameters (not docs/: a command
    that writes there is one of the exempt, long ones)."""
    for folder in ("scripts", "models", "hyperparams"):
        (tmp_path / folder).symlink_to(ROOT / folder)
    python = str(Path(sys.executable).parent)
    done = subprocess.run(
        command,
        shell=True,
        cwd=tmp_path,
        env={**os.environ, "PATH": python + os.pathsep + os.environ["PATH"]},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]


def test_the_shell_commands_were_collected():
    assert len(SHELL_COMMANDS) >= 10 and any(
        c.endswith("python scripts/evaluate.py --num-envs 16") for c in SHELL_COMMANDS
    )
    assert [c for c in SHELL_COMMANDS if c not in _exempt()]  # some run here, not every one is exempt


HISTORY = re.compile(
    "|".join(
        [
            r"\b" + "ses" + r"sions?\b",  # pytest's scope of that name is taken out of each line first
            r"\bsprints?\s+\d",
            r"\bissues?\s+#?\d",
            r"\bworking\s+periods?\b",
        ]
    ),
    re.IGNORECASE,
)
TEXT_SUFFIXES = {".py", ".md", ".toml", ".yml", ".yaml", ".json", ".txt", ".cfg", ".urdf", ""}


def test_no_file_refers_to_the_projects_development_history():
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.fail("this test reads the tracked files with git: run it in a git checkout")
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    assert len(tracked) > 100
    hits = []
    for name in tracked:
        path = ROOT / name
        if path.suffix not in TEXT_SUFFIXES or not path.is_file():
            continue
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
            if HISTORY.search(line.replace('scope="session"', "")):
                hits.append(f"{name}:{number}: {line.strip()[:100]}")
    assert hits == []


def test_the_history_pattern_finds_what_it_must():
    for text in ("in " + "ses" + "sion 12", "Ses" + "sion 5: the interfaces", "iss" + "ue 19", "iss" + "ue #3"):
        assert HISTORY.search(text), text
    assert not HISTORY.search('@pytest.fixture(scope="session")'.replace('scope="session"', ""))


def test_the_benchmark_reads_each_trees_main_command_from_its_readme(tmp_path):
    """`benchmark.py policies --against REV --evaluate` times each tree's README main command as written."""
    from baselines.benchmarks.policies import readme_main_args

    assert readme_main_args(ROOT) == ("--num-envs", "16")
    (tmp_path / "README.md").write_text(
        "# old\n\npython3 -m venv .venv && . .venv/bin/activate && pip install -e . && python scripts/evaluate.py\n"
    )
    assert readme_main_args(tmp_path) == ()
    (tmp_path / "README.md").write_text("# no command\n\n`python scripts/evaluate.py --episodes 5`\n")
    with pytest.raises(ValueError, match="has no main command"):
        readme_main_args(tmp_path)
