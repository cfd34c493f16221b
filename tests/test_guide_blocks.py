"""Every fenced code block of the guides runs, so the documentation cannot go stale.

The rules (also in docs/architecture.md, "Documentation that runs"):

- the blocks of a page run in the page's order, in a temporary folder that
  holds ``run/`` (the output of ``lqrl train --duration 30 --out run``) and
  ``dc_motor.fmu`` (``lqrl fmu build``), which the pages use, as a reader
  would run them one after the other; ``python`` blocks share one namespace
  per page;
- in ``bash``/``sh`` blocks every line that starts with ``lqrl `` is run (a
  trailing ``\\`` continues it), with durations capped at
  :data:`MAX_DURATION` simulated seconds, ``--runs`` at :data:`MAX_RUNS` and
  the runs of ``lqrl reproduce`` (and of ``reproduce()``) computed in this
  process by one thread instead of a new worker process (starting one, a fresh
  interpreter importing lqrl and loading the compiled loop, was about half of
  each call's time; the process pool is tested in ``tests/test_reproduce.py``),
  so a 600-s example is checked in seconds; so are ``cc ...`` and ``./PROGRAM``
  lines; other lines (installs, benchmark scripts, tools) are not run;
- a ``c`` block with ``file=NAME`` in its info string is written to ``NAME``
  (e.g. the ``main.c`` a later ``cc`` line compiles);
- a block whose info string holds ``notest`` (```` ```python notest ````) is
  not run: it needs what CI has not (a cluster, a third-party FMU, a process
  killed half-way) or shows a synopsis with placeholders. ``text`` blocks
  (outputs) are not run.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import warnings
from collections.abc import Iterator
from concurrent.futures import Executor, ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import matplotlib
import pytest
from markdown_it import MarkdownIt

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: Longest simulated duration (s) a documented CLI call is run with here.
MAX_DURATION = 3.0
#: Most runs per variant a documented ``lqrl reproduce`` is run with here.
MAX_RUNS = 1

#: Fence languages that run, and as what.
LANGUAGES = {"python": "python", "py": "python", "bash": "shell", "sh": "shell", "c": "file"}

#: Shell commands besides ``lqrl`` that run (a C compiler and the program it built).
COMMANDS = ("cc ", "./")


def _fences(page: Path) -> list[tuple[int, str, str]]:
    """``(line, language, code)`` of the page's runnable fenced blocks, in order."""
    out = []
    for token in MarkdownIt().parse(page.read_text(encoding="utf-8")):
        info = token.info.split() if token.type == "fence" else []
        if info and info[0] in LANGUAGES and "notest" not in info[1:]:
            kind = LANGUAGES[info[0]]
            name = next((o[5:] for o in info[1:] if o.startswith("file=")), None)
            if kind == "file" and name is None:
                continue                    # a C fragment, not a file
            out.append((token.map[0] + 1, kind if name is None else f"file={name}",
                        token.content))
    return out


def _cli_lines(code: str) -> list[str]:
    lines, joined = [], ""
    for raw in code.splitlines():
        joined += raw.strip() if joined else raw.rstrip()
        if joined.endswith("\\"):
            joined = joined[:-1] + " "
            continue
        if joined.lstrip().startswith(("lqrl ", *COMMANDS)):
            lines.append(joined.strip())
        joined = ""
    return lines


def _capped(args: list[str]) -> list[str]:
    """``args`` with ``--duration`` at most MAX_DURATION and ``--runs`` at most MAX_RUNS
    (``train`` without ``--duration`` gets MAX_DURATION instead of its 600 s)."""
    caps = {"--duration": MAX_DURATION, "--runs": MAX_RUNS}
    out = list(args)
    for i, arg in enumerate(out[:-1]):
        if arg in caps:
            out[i + 1] = f"{min(float(out[i + 1]), caps[arg]):g}"
    if out[:1] in (["train"], ["reproduce"]) and "--duration" not in out and (
            "--resume" not in out or out[0] == "reproduce"):
        out += ["--duration", f"{MAX_DURATION:g}"]
    if out[:1] == ["reproduce"] and "--runs" not in out:
        out += ["--runs", str(MAX_RUNS)]
    if out[:1] == ["reproduce"] and "--workers" not in out and "--scheduler" not in out:
        out += ["--workers", "1"]            # parsed as documented; the runs go to _in_process
    return out


BLOCKS = [(p, b) for p in PAGES if (b := [f for f in _fences(p)
                                            if f[1] != "shell" or _cli_lines(f[2])])]


@pytest.fixture(scope="session")
def materials(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with ``run/`` (a 30-s ``lqrl train``) and ``dc_motor.fmu``."""
    from lqrl.cli import main
    from lqrl.plants.fmu_build import build_fmu

    folder = tmp_path_factory.mktemp("guide_materials")
    assert main(["train", "--duration", "30", "--out", str(folder / "run")]) == 0
    build_fmu(folder / "dc_motor.fmu")
    return folder


@contextmanager
def _in_process(*_args: Any, **_kwargs: Any) -> Iterator[tuple[Executor, dict[str, Any]]]:
    """Stands in for ``lqrl.reproduction.runner.open_executor``: one thread here."""
    with ThreadPoolExecutor(max_workers=1) as pool:
        yield pool, {"executor": "thread in the test process", "workers": 1}


@pytest.fixture
def workdir(materials: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    shutil.copytree(materials / "run", tmp_path / "run")
    shutil.copy(materials / "dc_motor.fmu", tmp_path / "dc_motor.fmu")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("lqrl.reproduction.pipeline.open_executor", _in_process)
    return tmp_path


@pytest.mark.parametrize(("page", "blocks"), BLOCKS, ids=[p.name for p, _ in BLOCKS])
def test_blocks_run(page: Path, blocks: list[tuple[int, str, str]], workdir: Path) -> None:
    import matplotlib.pyplot as plt

    from lqrl.cli import main

    namespace: dict = {"__name__": "__main__"}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)   # e.g. Agg cannot show()
            for line, language, code in blocks:
                if language == "python":
                    exec(compile(code, f"{page.name}, block at line {line}", "exec"), namespace)
                    continue
                if language.startswith("file="):
                    (workdir / language[5:]).write_text(code)
                    continue
                for call in _cli_lines(code):
                    words = shlex.split(call, comments=True)
                    if words[0] != "lqrl":
                        done = subprocess.run(words, capture_output=True, text=True, check=False)
                        assert done.returncode == 0, (f"{page.name}, block at line {line}: "
                                                      f"{call!r}: {done.stderr}")
                        continue
                    args = _capped(words[1:])
                    assert main(args) == 0, (f"{page.name}, block at line {line}: {call!r} "
                                             f"(run as lqrl {shlex.join(args)})")
    finally:
        plt.close("all")


def test_collector_finds_the_blocks() -> None:
    # a collector that found nothing would make the two tests above pass vacuously
    python = [f for _, blocks in BLOCKS for f in blocks if f[1] == "python"]
    shell = [c for _, blocks in BLOCKS for f in blocks if f[1] == "shell"
             for c in _cli_lines(f[2])]
    assert len(python) >= 30 and sum(c.startswith("lqrl train") for c in shell) >= 5
    assert _capped(["train", "--duration", "600"]) == ["train", "--duration", "3"]
    assert _capped(["reproduce"]) == ["reproduce", "--duration", "3", "--runs", "1",
                                       "--workers", "1"]
    assert _cli_lines("lqrl cosim --a \\\n    --b  # c\npip x\n") == ["lqrl cosim --a  --b  # c"]
    assert re.search("notest", Path(__file__).read_text())
