"""Every reference a user can read resolves: no document outside the repository is cited,
every "docs/method.md §n" names a section that exists, every file path cited is there, and
the paper's equation, algorithm, figure and section numbers are ones the paper has.

The texts checked: package sources (docstrings, comments, help strings, report templates),
the --help of every command, docs/, README.md, the examples, the tests and benchmarks, and
the pages of a quick reproduction.
"""

from __future__ import annotations

import functools
import json
import re
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from cyberfree.cli import main

ROOT = Path(__file__).resolve().parent.parent
METHOD = ROOT / "docs" / "method.md"
TEXT_SUFFIXES = {".py", ".toml", ".md", ".html", ".css", ".js", ".txt", ".yml", ".yaml",
                 ".ipynb", ".cfg", ".j2"}
#: files that name the forbidden patterns in order to look for them
SELF = {Path(__file__).resolve()}
#: file names the package writes (cited as outputs, not as documents of the repository)
OUTPUT_NAMES = {"report.md"}

#: documents users do not have; a working note, an issue tracker or a private path
ABSENT = [
    (re.compile(r"\bSPEC\b"), "the reference specification is not in the repository"),
    (re.compile(r"\bARCHITECTURE\.md\b"), "ARCHITECTURE.md is not in the repository"),
    (re.compile(r"/work/shared\b"), "a path outside the repository"),
    (re.compile(r"\bissue(?:'s)? \d+|\bthe issue's\b", re.IGNORECASE),
     "the issue tracker is not in the repository"),
]
#: one citation of a docs page's sections: "docs/method.md §5.2" and any "§n" joined to it
#: by commas, "and" or dashes ("docs/method.md §8, §9", "§1-3")
_NUM = r"\d+(?:\.\d+)*"
PAGE_RUN = re.compile(rf"(?:docs/)?([\w-]+)\.md\s+§({_NUM}(?:\s*(?:,|and|-|–)\s*§?{_NUM})*)")
SECTION = re.compile(rf"§\s*({_NUM})")
MD_PATH = re.compile(r"(?<![\w./-])([\w./-]+\.md)\b")
#: what the paper has: Eq. 1-9, Alg. 1-2, Fig. 1-14, Sec. I-IX
PAPER = {"Eq": 9, "Alg": 2, "Fig": 14}
PAPER_NUM = re.compile(r"\b(Eq|Alg|Fig)s?\.\s*(\d+)((?:\s*(?:,|-|–|and)\s*\d+)*)")
ROMAN = {"I": 1, "II": 2, "III": 3, "IV": 4, "V": 5, "VI": 6, "VII": 7, "VIII": 8, "IX": 9}
PAPER_SEC = re.compile(r"\bSec\.\s*([IVX]+)\b")


@functools.cache
def sections(page: str) -> frozenset[str]:
    """The numbers of the headings of docs/``page``.md ("## 5. Metrics", "### 5.2 K-L ...")."""
    path = ROOT / "docs" / f"{page}.md"
    text = path.read_text(encoding="utf-8") if path.is_file() else ""
    return frozenset(re.findall(r"^#{2,6}\s+(\d+(?:\.\d+)*)\.?\s", text, re.MULTILINE))


def _numbers(run: str) -> list[str]:
    return re.findall(_NUM, run)


def problems(text: str, where: str, own_page: str | None = None) -> list[str]:
    """Every unresolvable reference in ``text``, as 'where: what'; ``own_page`` is the docs
    page (``"method"``) the text is, whose bare "§n" refer to itself."""
    out: list[str] = []
    for pattern, why in ABSENT:
        for m in pattern.finditer(text):
            out.append(f"{where}: {m.group(0)!r}: {why}")
    covered: set[int] = set()
    for m in PAGE_RUN.finditer(text):
        covered.update(range(m.start(), m.end()))
        for num in _numbers(m.group(2)):
            if num not in sections(m.group(1)):
                out.append(f"{where}: docs/{m.group(1)}.md §{num} does not exist")
    for m in SECTION.finditer(text):
        if m.start() in covered:
            continue
        if own_page is None:
            out.append(f"{where}: {m.group(0)!r} does not say which document "
                       "(write 'docs/method.md §n', or Sec./Eq./Alg./Fig. for the paper)")
        elif m.group(1) not in sections(own_page):
            out.append(f"{where}: §{m.group(1)} does not exist in docs/{own_page}.md")
    for m in PAPER_NUM.finditer(text):
        kind, nums = m.group(1), [m.group(2), *re.findall(r"\d+", m.group(3))]
        for num in nums:
            if not 1 <= int(num) <= PAPER[kind]:
                out.append(f"{where}: {kind}. {num}: the paper has {kind}. 1-{PAPER[kind]}")
    for m in PAPER_SEC.finditer(text):
        if m.group(1) not in ROMAN:
            out.append(f"{where}: Sec. {m.group(1)}: the paper has Sec. I-IX")
    return out


def _path_problems(text: str, where: str, base: Path) -> list[str]:
    out = []
    bases = [ROOT, base, *(d for d in (ROOT / "docs").rglob("*") if d.is_dir()), ROOT / "docs"]
    for m in MD_PATH.finditer(text):
        name = m.group(1)
        if Path(name).name in OUTPUT_NAMES:
            continue
        if not any((b / name).exists() for b in bases):
            out.append(f"{where}: {name} is not in the repository")
    return out


def _text_of(path: Path) -> str:
    text = path.read_text(encoding="utf-8")
    if path.suffix == ".ipynb":
        nb = json.loads(text)
        text = "\n".join("".join(c.get("source", "")) for c in nb.get("cells", []))
    return text


def repository_texts() -> list[Path]:
    """Every user-facing text file of the repository (sources, docs, examples, tests)."""
    files = [ROOT / "README.md", ROOT / "mkdocs.yml"]
    for top in ("src", "docs", "examples", "tests", "benchmarks"):
        files += [p for p in (ROOT / top).rglob("*") if p.is_file()
                  and p.suffix in TEXT_SUFFIXES and "__pycache__" not in p.parts
                  and not any(part.endswith(".egg-info") for part in p.parts)]
    return sorted(p for p in files if p.exists() and p.resolve() not in SELF)


def help_texts() -> dict[str, str]:
    """The --help output of every command and subcommand, by command line."""
    out: dict[str, str] = {}
    runner = CliRunner()

    def walk(cmd: click.Command, path: list[str]) -> None:
        res = runner.invoke(main, [*path, "--help"], terminal_width=200)
        assert res.exit_code == 0, (path, res.output)
        out[" ".join(["cyberfree", *path])] = res.output
        if isinstance(cmd, click.Group):
            for name, sub in cmd.commands.items():
                walk(sub, [*path, name])

    walk(main, [])
    return out


def test_method_sections_are_numbered_and_unique():
    """Every section of docs/method.md can be cited: it has a number, and only it has it."""
    heads = re.findall(r"^#{2,3}\s+(\S+)", METHOD.read_text(), re.MULTILINE)
    assert heads and all(re.fullmatch(r"\d+(\.\d+)*\.?", h) for h in heads), heads
    nums = [h.rstrip(".") for h in heads]
    assert len(nums) == len(set(nums)), "a section number is used twice"


@pytest.mark.parametrize("path", repository_texts(), ids=lambda p: str(p.relative_to(ROOT)))
def test_repository_text_references_resolve(path):
    text = _text_of(path)
    where = str(path.relative_to(ROOT))
    docs_page = path.parent == ROOT / "docs" and path.suffix == ".md"
    found = problems(text, where, own_page=path.stem if docs_page else None)
    found += _path_problems(text, where, path.parent)
    assert not found, "\n".join(found)


def test_every_help_text_references_resolve():
    texts = help_texts()
    assert {"cyberfree", "cyberfree evaluate", "cyberfree design"} <= set(texts)
    found = [p for cmd, text in texts.items() for p in problems(text, cmd)]
    assert not found, "\n".join(found)


def test_report_pages_references_resolve(quick_reproduction):
    out = quick_reproduction.report.parent
    found = []
    for name in ("report.md", "report.html"):
        text = re.sub(r"data:[^\"')\s]+", "", (out / name).read_text(encoding="utf-8"))
        found += problems(text, name)
    assert not found, "\n".join(found)


@pytest.mark.parametrize("text, expected", [
    ("see SPEC §8", 2),                          # the absent document, and a bare §
    ("(docs/method.md §5.3)", 0),
    ("(docs/method.md §8, §9; paper Alg. 2)", 0),
    ("(docs/method.md §99)", 1),                 # no such section
    ("(method §5.2)", 1),                        # which document?
    ("paper Eq. 8-9, Fig. 5", 0),
    ("paper Eq. 12", 1),
    ("Sec. VII-VIII", 0),
    ("as issue 5 asks", 1),
    ("the issue's JSON shape", 1),
    ("(docs/nowhere.md §1)", 1),
])
def test_the_checker_finds_what_it_should(text, expected):
    assert len(problems(text, "t")) == expected
