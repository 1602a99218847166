"""The docs and the results tree agree: every results file is cited by its full path in some
document, every path a document cites exists, and no document tells the project's work history."""

import pathlib
import re
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
RESULTS = "benchmarks/results/"
# repository paths in prose or code spans, cited from the root
PATH = re.compile(r"(?<![\w/.(-])((?:benchmarks|docs|studies|checkpoints|eval|envs|rl2ac_jax|train|tests)/[\w./+-]*\w)")
LINK = re.compile(r"\]\(([^)\s#]+)(?:#[^)]*)?\)")
HISTORY = re.compile(r"\b(?:(?:twenty|thirty)-\w+|[a-z]+th|first|second|third)\s+session\b|\bsessions?\b|\bowed\b"
                     r"|\bissues? #?\d+|\bissue-\d+|\bthe issue\b|\bissue's\b|could not be (?:started|had)"
                     r"|no GPU could|\bnext link\b|\bdevice calls?\b|\bthe call allowed\b|\btime ran out\b", re.I)
NOT_IN_REPO = ("benchmarks/out/",)  # written by the commands the docs show; ignored by git


def _tracked(*patterns):
    out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", *patterns], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return [p for p in out.split() if (ROOT / p).exists()]


def _docs():
    return [ROOT / p for p in _tracked("*.md")]


@pytest.fixture(scope="module")
def docs():
    return {p: p.read_text() for p in dict.fromkeys(_docs())}


def test_every_results_file_is_cited_by_its_full_path(docs):
    text = "\n".join(docs.values())
    files = [p for p in _tracked(RESULTS) if p.count("/") >= 3]
    assert files, "no results files"
    missing = [p for p in files if p not in text]
    assert not missing, f"{len(missing)} results files cited nowhere, e.g. {missing[:5]}"


def test_every_cited_path_exists(docs):
    bad = []
    for doc, text in docs.items():
        for m in PATH.finditer(text):
            path = m.group(1).rstrip(".")
            if path.startswith(NOT_IN_REPO) or "*" in path:
                continue
            if not (ROOT / path).exists():
                bad.append(f"{doc.relative_to(ROOT)}: {path}")
        for m in LINK.finditer(text):
            target = m.group(1)
            if re.match(r"[a-z]+:", target):
                continue
            if not (doc.parent / target).exists():
                bad.append(f"{doc.relative_to(ROOT)}: link {target}")
    assert not bad, bad[:20]


def test_no_document_tells_the_work_history(docs):
    bad = [f"{doc.relative_to(ROOT)}:{i}: {line.strip()[:100]}" for doc, text in docs.items()
           for i, line in enumerate(text.splitlines(), 1) if HISTORY.search(line)]
    assert not bad, bad[:20]


def test_the_three_docs_stay_short():
    lines = lambda p: len((ROOT / p).read_text().splitlines())  # noqa: E731
    assert lines("README.md") <= 200 and lines("RESULTS.md") <= 400 and lines("docs/performance.md") <= 250


def test_the_move_map_names_existing_files():
    rows = [line.split("\t") for line in (ROOT / RESULTS / "MOVES.tsv").read_text().splitlines()[1:] if line]
    assert rows and all((ROOT / new).is_file() and not (ROOT / old).exists() for old, new in rows)


def test_the_results_index_names_the_docs_that_cite_each_file():
    """benchmarks/results/README.md's "discussed in" column is what the docs cite today
    (`python benchmarks/results/index.py` rewrites it)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("results_index", ROOT / "benchmarks/results/index.py")
    index = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(index)
    text = index.INDEX.read_text()
    stale = [(a, b) for a, b in zip(text.splitlines(), index.rewrite(text, index.documents()).splitlines()) if a != b]
    assert not stale, f"{len(stale)} rows of the results index are stale, e.g. {stale[0][0][:120]}: run python benchmarks/results/index.py"
