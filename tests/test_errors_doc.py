"""docs/errors.md follows the code: every row of its table of bad input is run
and must raise the documented class with the documented message.

The page's Python blocks are executed first, in order, in one namespace (they
define ``P``, ``G``, ``KW``, ``NaNPlant``, ...); then each table row's
expression is evaluated in it. A row whose expression starts with ``lqrl `` is a
command line, run through :func:`lqrl.cli.main`: it must exit with the
documented status and print exactly the documented line on standard error. In
a documented message ``…`` matches any text; everything else must match exactly.
Rows that use the FMU run on the DC motor FMU built here (skipped without CMake).
"""

from __future__ import annotations

import builtins
import re
import shlex
import shutil
from pathlib import Path
from typing import Any

import pytest

import lqrl
import lqrl.errors
from lqrl.cli import main

DOC = Path(__file__).resolve().parents[1] / "docs" / "errors.md"
TABLE_HEADER = ["area", "bad input", "expression", "error", "message"]
CLASS_HEADER = ["class", "also a", "raised when"]


def split_row(line: str) -> list[str]:
    """Cells of a Markdown table row; ``|`` inside a code span does not split."""
    inner = line.strip()[1:]
    inner = inner[:-1] if inner.endswith("|") else inner
    cells, cell, code = [], "", False
    for ch in inner:
        if ch == "`":
            code = not code
        if ch == "|" and not code:
            cells.append(cell.strip())
            cell = ""
        else:
            cell += ch
    cells.append(cell.strip())
    return cells


def tables(text: str, header: list[str]) -> list[list[str]]:
    """Body rows of every table in ``text`` whose header is ``header``."""
    rows: list[list[str]] = []
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("|") and split_row(line) == header:
            for body in lines[i + 2:]:
                if not body.startswith("|"):
                    break
                cells = split_row(body)
                assert len(cells) == len(header), body
                rows.append(cells)
    return rows


def code(cell: str) -> str:
    """The text of a cell that is one code span."""
    assert cell.startswith("`") and cell.endswith("`") and cell.count("`") == 2, cell
    return cell[1:-1]


def matches(documented: str, actual: str) -> bool:
    """``actual`` equals ``documented``, where ``…`` stands for any text."""
    pattern = ".*".join(re.escape(part) for part in documented.split("…"))
    return re.fullmatch(pattern, actual, re.DOTALL) is not None


TEXT = DOC.read_text(encoding="utf-8")
ROWS = tables(TEXT, TABLE_HEADER)
CLASSES = tables(TEXT, CLASS_HEADER)


def _row_id(row: list[str]) -> str:
    return f"{row[0]}: {row[1]}"


@pytest.fixture(scope="module")
def fmu_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if shutil.which("cmake") is None:
        pytest.skip("building the FMU needs CMake")
    from lqrl.plants.fmu_build import build_fmu

    return build_fmu(tmp_path_factory.mktemp("errors_doc_fmu") / "dc_motor.fmu")


@pytest.fixture(scope="module")
def namespace(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The page's Python blocks, executed in order (in a scratch directory)."""
    blocks = re.findall(r"```python\n(.*?)```", TEXT, re.DOTALL)
    assert blocks
    ns: dict[str, Any] = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(tmp_path_factory.mktemp("errors_doc"))
        for i, block in enumerate(blocks):
            exec(compile(block, f"{DOC.name} block {i}", "exec"), ns)
    return ns


def test_the_table_is_long_and_covers_every_area() -> None:
    assert len(ROWS) >= 30
    python_rows = [r for r in ROWS if not code(r[2]).startswith("lqrl ")]
    assert len(python_rows) >= 25
    areas = {r[0] for r in ROWS}
    for area in ("Problem", "DC motor", "LQR", "RBF grid", "constraints", "QP fit",
                 "LSPIConfig", "learner", "learn", "checkpoint", "evaluation",
                 "LinearPlant", "FMU", "CLI", "plant"):
        assert area in areas, area
    assert len({code(r[2]) for r in ROWS}) == len(ROWS), "a row is listed twice"


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # inf model
@pytest.mark.parametrize("row", ROWS, ids=[_row_id(r) for r in ROWS])
def test_documented_error(row: list[str], namespace: dict[str, Any], request: pytest.FixtureRequest,
                          tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                          capsys: pytest.CaptureFixture[str]) -> None:
    expression, error, message = code(row[2]), row[3], code(row[4])
    monkeypatch.chdir(tmp_path)              # nothing a row might write lands in the checkout
    if expression.startswith("lqrl "):
        status = re.fullmatch(r"exit (\d+)", error)
        assert status, f"a CLI row's error must read 'exit N', got {error!r}"
        capsys.readouterr()
        try:
            exit_code = main(shlex.split(expression)[1:])
        except SystemExit as exc:            # argparse's own errors
            exit_code = exc.code
        out = capsys.readouterr()
        assert exit_code == int(status.group(1)), (exit_code, out.err)
        lines = out.err.splitlines()
        assert len(lines) == 1, f"expected one line on stderr, got {lines}"
        assert matches(message, lines[0]), f"\ndocumented: {message}\nactual:     {lines[0]}"
        return
    ns = dict(namespace)
    if re.search(r"\bFMU\b", expression):
        ns["FMU"] = str(request.getfixturevalue("fmu_path"))
    cls = getattr(lqrl, error, None)
    assert isinstance(cls, type) and issubclass(cls, lqrl.LqrlError), error
    with pytest.raises(lqrl.LqrlError) as info:
        eval(expression, ns)
    assert type(info.value) is cls, f"{type(info.value).__name__}: {info.value}"
    actual = str(info.value)
    assert matches(message, actual), f"\ndocumented: {message}\nactual:     {actual}"


def test_the_class_table_is_the_hierarchy() -> None:
    listed = {code(r[0]) for r in CLASSES}
    assert listed == set(lqrl.errors.__all__)
    for row in CLASSES:
        cls = getattr(lqrl, code(row[0]))
        bases = [code(b.strip()) for b in row[1].split(",")]
        for name in bases:
            base = getattr(lqrl, name, None) or getattr(builtins, name)
            assert issubclass(cls, base), (cls, base)
        # the parents listed are exactly the class's direct bases
        assert {b.__name__ for b in cls.__bases__} == set(bases), (cls, cls.__bases__)


def test_matching_rules() -> None:
    assert matches("a: expected 1, got 2", "a: expected 1, got 2")
    assert not matches("a: expected 1, got 2", "a: expected 1, got 2 and more")
    assert matches("a: expected …, got 2", "a: expected anything, got 2")
    assert matches("prefix …", "prefix and the rest")
    assert not matches("b: …", "a: expected 1")
    assert split_row("| x | `a | b` | c |") == ["x", "`a | b`", "c"]
