"""The README's commands run as written, in order, in one fresh folder.

Every line of the README's ```bash blocks runs in a temporary working directory laid out as
the checkout the README speaks from (``.venv`` is the environment the suite runs in, ``scripts``
the repository's), in the order the README gives them, after the files the README shows (a
```toml or ```python block whose first line is ``# NAME.toml`` or ``# NAME.py``) are written
there; ```python blocks also run as scripts. Each line runs in bash as typed, after the venv activation the README asks for
(:data:`ACTIVATE`), so ``rtht`` and ``python`` are what a user's shell finds. The test changes
a command only to make it short (:func:`shortened`: fewer simulated seconds, the smoke mode of
the benchmarks and scripts) and never changes a folder or an option. The installation line of
the quickstart is the environment the suite runs in (its venv and pip steps are skipped); its
last command, ``.venv/bin/rtht run``, runs as written.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
#: Simulated seconds of every run the README's commands start (assumed: long enough to start
#: the plant and the coordinator and to write every output, short enough for the suite).
SHORT = 0.3
#: The venv activation the README asks for once, before the commands after its Quickstart.
ACTIVATE = ". .venv/bin/activate"


def blocks(text: str, language: str) -> list[str]:
    """The bodies of the fenced code blocks of ``language``, in order."""
    return re.findall(rf"^```{language}\n(.*?)^```", text, flags=re.S | re.M)


def command_lines(text: str) -> list[str]:
    """Every command line of the ```bash blocks (comments and blank lines dropped)."""
    lines = []
    for block in blocks(text, "bash"):
        for line in block.splitlines():
            line = re.sub(r"\s+#.*$", "", line).strip()
            if line and not line.startswith("#"):
                lines.append(line)
    return lines


def named_files(text: str) -> dict[str, str]:
    """The files the README shows: {name: text} of the ```toml and ```python blocks whose
    first line names them (``# soft.toml``, ``# naive.py``)."""
    out = {}
    for language, suffix in (("toml", "toml"), ("python", "py")):
        for block in blocks(text, language):
            first = block.splitlines()[0].strip()
            match = re.fullmatch(rf"#\s*([\w.-]+\.{suffix})", first)
            if match:
                out[match.group(1)] = block
    return out


def shortened(words: list[str]) -> list[str]:
    """The same command, made short: runs last SHORT s, benchmarks and scripts smoke."""
    if words[:1] == ["rtht"] or words[:1] == [".venv/bin/rtht"]:
        sub = words[1] if len(words) > 1 else ""
        if sub == "run":
            words = [*words, "--set", f"run.duration={SHORT}"]
        elif sub in ("render", "sweep"):
            words = [*words, "--duration", str(SHORT)]
        elif sub == "bench":
            words = [*words, "--smoke"]
    elif words[:1] in (["python"], ["python3"]) and words[1:2] and words[1].endswith(".py"):
        words = [*words, "--smoke"]
    return words


def checkout_folder(tmp_path: Path) -> Path:
    """``tmp_path`` as the folder the README's commands run in: ``.venv`` (the suite's
    environment, with its activate script) and ``scripts`` beside the user's files."""
    venv = Path(sys.prefix)
    if (venv / "bin" / "activate").is_file():
        (tmp_path / ".venv").symlink_to(venv)
    else:  # not a venv (e.g. a system interpreter): its folder first on PATH, as activate does
        (tmp_path / ".venv" / "bin").mkdir(parents=True)
        (tmp_path / ".venv" / "bin" / "activate").write_text(
            f'export PATH="{Path(sys.executable).parent}:$PATH"\n')
    (tmp_path / "scripts").symlink_to(ROOT / "scripts")
    return tmp_path


def in_bash(words: list[str], env: dict[str, str]) -> list[str]:
    """``words`` as the user's shell runs them, after the README's venv activation."""
    assigned = [f"{key}={shlex.quote(value)}" for key, value in env.items()]
    return ["bash", "-c", " ".join([ACTIVATE, "&&", *assigned, shlex.join(words)])]


def split(line: str) -> tuple[dict[str, str], list[list[str]]]:
    """(environment assignments, commands) of a line of commands joined by ``&&``."""
    env: dict[str, str] = {}
    commands = []
    for part in line.split("&&"):
        words = shlex.split(part)
        while words and re.fullmatch(r"[A-Z_]+=\S*", words[0]):
            key, _, value = words.pop(0).partition("=")
            env[key] = value
        if words[:1] == ["python3"] and words[1:3] == ["-m", "venv"]:
            continue                       # the environment the suite runs in
        if words and words[0].endswith("/pip"):
            continue
        if words:
            commands.append(words)
    return env, commands


def test_the_readme_has_the_two_command_quickstart():
    text = README.read_text(encoding="utf-8")
    quick = text.split("## Quickstart", 1)[1].split("\n## ", 1)[0]
    lines = command_lines(quick)
    assert len(lines) == 2
    assert lines[0].endswith(".venv/bin/rtht run") and 'pip install -e ".[test]"' in lines[0]
    assert lines[1] == '.venv/bin/python -m pytest -m "not slow"'
    # ... and says once, before the commands that follow, to activate the venv.
    assert f"`{ACTIVATE}`" in quick


def runs_a_sweep(words: list[str]) -> bool:
    """A sweep (``rtht sweep``, or a script that runs one): minutes even when shortened."""
    return words[:2] == ["rtht", "sweep"] or any(w.endswith("league_table.py") for w in words)


@pytest.mark.slow  # the README's sweeps run dozens of cases: about 6 minutes in all
def test_every_readme_command_runs_in_order(tmp_path):
    _run_readme_commands(tmp_path, sweeps=True)


def test_every_readme_command_but_the_sweeps_runs_in_order(tmp_path):
    """The default suite's share: every command but the sweeps (tests/test_sweeps.py and
    tests/test_compare.py run each built-in sweep's machinery on short cases)."""
    _run_readme_commands(tmp_path, sweeps=False)


def _run_readme_commands(tmp_path, sweeps: bool) -> None:
    text = README.read_text(encoding="utf-8")
    folder = checkout_folder(tmp_path)
    for name, body in named_files(text).items():
        (folder / name).write_text(body, encoding="utf-8")
    # PYTHONPATH: this checkout's code, whichever checkout the suite's venv was installed from.
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": "egl"}
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    ran, expected = 0, 0
    for line in command_lines(text):
        extra, commands = split(line)
        for words in commands:
            if "pytest" in words or (not sweeps and runs_a_sweep(words)):
                continue                   # the suite itself; the sweeps in the slow test
            expected += 1
            proc = subprocess.run(in_bash(shortened(words), extra), cwd=folder, env=env,
                                  capture_output=True, text=True, timeout=900)
            if words[:2] == ["rtht", "view"]:
                # The viewer needs a display, and there is none here: one line, exit 2.
                assert proc.returncode == 2 and "no display" in proc.stderr, proc.stderr
            else:
                assert proc.returncode == 0, f"{line}\n{proc.stderr[-2000:]}"
            ran += 1
    assert ran == expected and ran >= 5    # every command ran; the parser found the README's


def test_the_readme_python_examples_run(tmp_path):
    text = README.read_text(encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for i, block in enumerate(blocks(text, "python")):
        script = tmp_path / f"example_{i}.py"
        script.write_text(block, encoding="utf-8")
        proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=900)
        assert proc.returncode == 0, f"example {i}:\n{proc.stderr[-2000:]}"


@pytest.mark.parametrize("line, expected", [
    ("rtht run soft.toml --out runs/soft", ["rtht", "run", "soft.toml", "--out", "runs/soft",
                                            "--set", f"run.duration={SHORT}"]),
    ("rtht bench", ["rtht", "bench", "--smoke"]),
    ("python scripts/reproduce_paper.py --out runs/paper",
     ["python", "scripts/reproduce_paper.py", "--out", "runs/paper", "--smoke"]),
    ("python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/rtht run",
     [".venv/bin/rtht", "run", "--set", f"run.duration={SHORT}"]),
])
def test_shortening_keeps_the_command(line, expected):
    _, commands = split(line)
    assert shortened(commands[-1]) == expected


def test_a_line_runs_in_bash_after_the_activation():
    assert in_bash(["rtht", "render", "--out", "runs/video"], {"MUJOCO_GL": "egl"}) == [
        "bash", "-c", f"{ACTIVATE} && MUJOCO_GL=egl rtht render --out runs/video"]
