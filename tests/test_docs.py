"""The documentation points at things that exist.

- every relative Markdown link in README.md and docs/*.md names an existing file;
- every ``lqrl.xxx`` dotted name in the hand-written guides (prose, code spans
  and code blocks) resolves to a module or attribute, without a
  DeprecationWarning (so no old module path survives in them), and every
  backticked repository path there exists;
- .ci/run runs the README's Quickstart commands exactly as the README writes them;
- CITATION.cff and CHANGELOG.md name the package's version;
- the DC motor's one table of reference scores (docs/reproduction.md) is what
  lqrl.score and the DP reference (benchmarks/beyond_lqr.json) give.
"""

from __future__ import annotations

import importlib
import re
import warnings
from pathlib import Path

import pytest

import lqrl

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

#: Every Markdown file whose relative links are checked.
MARKDOWN = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted(DOCS.glob("*.md"))]

#: The guides whose backticked names and paths are checked.
GUIDES = [ROOT / "README.md"] + [DOCS / f"{name}.md" for name in (
    "index", "architecture", "getting-started", "method", "lqr-convention", "cli",
    "reproduction", "advanced", "errors", "performance", "export", "deep-rl", "plants",
    "nonlinear", "fmu", "errors-reliability", "beyond-lqr", "lqr-redesign", "problems",
    "watching", "files", "studies")]

#: Top-level folders a backticked repository path may start with.
REPO_FOLDERS = ("lqrl/", "tests/", "benchmarks/", "examples/", "docs/", "models/", ".ci/")

#: Paths the docs name that a build creates (the API reference's HTML).
BUILD_OUTPUT = ("docs/_build/", "docs/api/generated/")

_FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
_INLINE_CODE = re.compile(r"`[^`\n]+`")
_LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_DOTTED = re.compile(r"(?<![\w.])lqrl(?:\.[A-Za-z_]\w*)+(?::[A-Za-z_]\w*)?")


def _prose(text: str) -> str:
    """``text`` without fenced code blocks and inline code (links there are not links)."""
    return _INLINE_CODE.sub("", _FENCE.sub("", text))


def _code_spans(text: str) -> list[str]:
    """The contents of the inline code spans of ``text``, outside fenced blocks."""
    return [span[1:-1] for span in _INLINE_CODE.findall(_FENCE.sub("", text))]


def _relative_links(path: Path) -> list[str]:
    targets = _LINK.findall(_prose(path.read_text(encoding="utf-8")))
    return [t for t in targets if not re.match(r"^([a-z][a-z0-9+.-]*:|#)", t)]


def _resolve(dotted: str) -> object:
    """Import the longest importable prefix of ``dotted``, then get the rest as attributes.

    ``module:name`` (the notation of method.md) is ``module.name``; only the
    first name after the colon is checked, since the docs may go on to
    private members that change more often than the public ones.
    """
    parts = dotted.replace(":", ".").split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for attribute in parts[cut:]:
            obj = getattr(obj, attribute)
        return obj
    raise ModuleNotFoundError(dotted)


def _exists(path: Path, target: str) -> bool:
    """Whether ``target`` (relative to ``path``) exists, or is a page the examples
    gallery generates from ``examples/`` (``docs/auto_examples/NAME``)."""
    file = (path.parent / target.split("#", 1)[0]).resolve()
    gallery = (DOCS / "auto_examples").resolve()
    if file.parent == gallery:
        source = "GALLERY_HEADER.rst" if file.stem == "index" else f"{file.stem}.py"
        return (ROOT / "examples" / source).exists()
    return file.exists()


@pytest.mark.parametrize("path", MARKDOWN, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_point_at_files(path: Path) -> None:
    missing = [t for t in _relative_links(path) if not _exists(path, t)]
    assert missing == [], f"{path.name} links to files that do not exist: {missing}"


def test_gallery_links_need_their_example(tmp_path: Path) -> None:
    assert _exists(DOCS / "index.md", "auto_examples/index.rst")
    assert _exists(DOCS / "index.md", "auto_examples/dc_motor.rst")
    assert not _exists(DOCS / "index.md", "auto_examples/no_such_example.rst")
    assert not _exists(DOCS / "index.md", "no_such_page.md")


def test_link_check_sees_links() -> None:
    # If the pattern found nothing, the check above would be empty.
    assert "CHANGELOG.md" in _relative_links(ROOT / "README.md")
    assert "getting-started.md" in _relative_links(DOCS / "index.md")


def test_readme_names_pages_the_site_has() -> None:
    """The README's documentation section names built pages (``X.html``) of the site,
    each made from a source under docs/ (or the gallery from examples/)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Documentation", 1)[1].split("\n## ", 1)[0]
    pages = re.findall(r"`([\w/-]+)\.html`", section)
    assert {"index", "getting-started", "auto_examples/index", "api/index"} <= set(pages)
    missing = [p for p in pages if not (p == "auto_examples/index" or any(
        (DOCS / f"{p}{suffix}").exists() for suffix in (".md", ".rst")))]
    assert missing == [], f"README names pages the site does not have: {missing}"


@pytest.mark.parametrize("path", GUIDES, ids=lambda p: str(p.relative_to(ROOT)))
def test_dotted_names_resolve(path: Path) -> None:
    names = sorted(set(_DOTTED.findall(path.read_text(encoding="utf-8"))))
    broken = []
    for name in names:
        with warnings.catch_warnings():
            warnings.simplefilter("error", DeprecationWarning)
            try:
                _resolve(name)
            except (ImportError, AttributeError, DeprecationWarning) as exc:
                broken.append(f"{name}: {type(exc).__name__}: {exc}")
    assert broken == [], f"{path.name} names what lqrl no longer has:\n" + "\n".join(broken)


@pytest.mark.parametrize("path", GUIDES, ids=lambda p: str(p.relative_to(ROOT)))
def test_repository_paths_exist(path: Path) -> None:
    spans = _code_spans(path.read_text(encoding="utf-8"))
    paths = {s.split()[0].split(":")[0].rstrip(",.") for s in spans if s.startswith(REPO_FOLDERS)}
    paths = {p for p in paths  # patterns and build output are not paths to check
             if not re.search(r"[<>*{}\[\]$]", p) and not p.startswith(BUILD_OUTPUT)}
    missing = sorted(p for p in paths if not (ROOT / p).exists())
    assert missing == [], f"{path.name} names paths that do not exist: {missing}"


def test_resolve_rejects_what_lqrl_lacks() -> None:
    with pytest.raises(AttributeError):
        _resolve("lqrl.learning.basis.NoSuchName")
    assert _resolve("lqrl.learning.basis.RBFGrid").__name__ == "RBFGrid"


def _quickstart_commands() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Quickstart", 1)[1]
    block = re.search(r"```bash\n(.*?)```", section, re.S)
    assert block is not None, "README's Quickstart has no bash block"
    return [line.strip() for line in block.group(1).splitlines()
            if line.strip() and not line.lstrip().startswith("#")]


def test_ci_runs_the_readme_commands_in_order() -> None:
    commands = _quickstart_commands()
    assert len(commands) >= 2
    ci_lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    positions = []
    for command in commands:
        hits = [i for i, line in enumerate(ci_lines)
                if line == command or line.startswith(command + " || exit")]
        assert hits, f".ci/run does not run the README's command {command!r}"
        positions.append(hits[0])
    assert positions == sorted(positions), "README commands run out of order in .ci/run"


def test_citation_names_the_version_and_the_paper() -> None:
    text = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    assert re.search(r"^cff-version: 1\.2\.0$", text, re.M)
    assert re.search(rf"^version: \"?{re.escape(lqrl.__version__)}\"?$", text, re.M)
    assert "preferred-citation:" in text
    assert "Using prior knowledge to accelerate online least-squares policy iteration" in text


def test_citation_is_valid_yaml() -> None:
    yaml = pytest.importorskip("yaml")
    data = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert data["cff-version"] == "1.2.0"
    assert str(data["version"]) == lqrl.__version__
    for key in ("title", "message", "authors", "type"):
        assert data[key], key
    paper = data["preferred-citation"]
    assert paper["type"] == "conference-paper"
    assert [a["family-names"] for a in paper["authors"]] == [
        "Buşoniu", "De Schutter", "Babuška", "Ernst"]
    assert paper["year"] == 2010


def test_changelog_has_a_section_for_this_version() -> None:
    text = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    headings = re.findall(r"^## \[([^\]]+)\]", text, re.M)
    assert lqrl.__version__ in headings or "Unreleased" in headings
    assert "0.1.0" in headings
    for kind in ("Added", "Changed", "Deprecated"):
        assert re.search(rf"^### {kind}$", text, re.M), kind


def _reference_scores() -> dict[str, list[float]]:
    """First cell -> the scores of the rows of reproduction.md's DC-motor reference table."""
    text = (DOCS / "reproduction.md").read_text(encoding="utf-8")
    section = text.split("## Reference scores of the DC motor", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and re.search(r"\d", cells[1]):
            rows[cells[0]] = [float(v.replace("−", "-").strip("* "))
                              for v in cells[1].split(";")]
    return rows


def test_dc_motor_reference_table_is_computed() -> None:
    """Each printed score is rounded to 0.01, so it lies within 0.005 (+ float noise)
    of what computes it."""
    import json

    import numpy as np

    rows = _reference_scores()
    assert len(rows) == 6, rows
    prefixes = {"zero": "$u \\equiv 0$", "greedy": "greedy policy of Q",
                "lqr": "saturated discounted LQR", "quantized": "LQR quantized",
                "dp": "optimal, value iteration", "dp3": "optimal with the learner"}
    row = {key: next(v for name, v in rows.items() if name.startswith(prefix))
           for key, prefix in prefixes.items()}
    problem = lqrl.dc_motor_problem()
    design = lqrl.discounted_lqr(problem)
    acts = problem.actions

    def quantized(x: np.ndarray) -> np.ndarray:
        u = design.policy(x, problem)
        return acts[np.argmin(np.abs(u - acts.T), axis=1)]

    computed = {"zero": lqrl.score(problem, lambda x: np.zeros((len(x), 1))),
                "lqr": lqrl.score(problem, lambda x: design.policy(x, problem)),
                "quantized": lqrl.score(problem, quantized)}
    for key, value in computed.items():
        assert row[key] == [pytest.approx(value, abs=0.0051)], key
    cases = json.loads((ROOT / "benchmarks" / "beyond_lqr.json").read_text())["cases"]
    case = next(c for c in cases if c["problem"] == "dc_motor" and c["plant"] == "model")
    assert row["dp"] == [pytest.approx(case["dp_41"], abs=0.0051),
                         pytest.approx(case["dp_41_tabulated"], abs=0.0051)]
    assert row["dp3"] == [pytest.approx(case["dp_learner_actions"], abs=0.0051),
                          pytest.approx(case["dp_learner_actions_tabulated"], abs=0.0051)]
    # the original online LSPI starts from Q = 0: its greedy policy picks the first action
    assert row["greedy"] == [pytest.approx(
        lqrl.score(problem, lambda x: np.repeat(acts[:1], len(x), axis=0)), abs=0.0051)]
