"""The results index's "discussed in" column (benchmarks/results/README.md), from the docs.

A row's column names every document that cites the row's file by its full path: README.md,
RESULTS.md and docs/ (not the index, not the results' own tables), then any non-Markdown file
the row already names (e.g. `checkpoints/rl2ac_a1_rough/policy.json`) that still cites it;
"this index" when nothing else does.

    python benchmarks/results/index.py            # from the repository root: rewrites the column
"""

from __future__ import annotations

import pathlib
import re
import subprocess

ROOT = pathlib.Path(__file__).resolve().parents[2]
INDEX = pathlib.Path(__file__).with_name("README.md")
ROW = re.compile(r"^\| `(benchmarks/results/[^`]+)` \| (.*) \| (.*) \|$")
CODE = re.compile(r"`([^`]+)`")
NONE = "this index"


def documents() -> dict[str, str]:
    """{path: text} of the tracked Markdown documents that discuss results."""
    out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "*.md"],
                         cwd=ROOT, check=True, capture_output=True, text=True).stdout.split()
    keep = [p for p in out if not p.startswith("benchmarks/results/") and (ROOT / p).is_file()]
    return {p: (ROOT / p).read_text() for p in sorted(keep, key=_order)}


def _order(path: str) -> tuple[int, str]:
    """README and RESULTS first, then docs/performance.md, then the studies by name."""
    return ({"README.md": 0, "RESULTS.md": 1, "docs/performance.md": 2}.get(path, 3), path)


def cites(text: str, path: str) -> bool:
    """Whether `text` names `path` itself (not a longer path that starts with it)."""
    return re.search(re.escape(path) + r"(?![\w/+-]|\.\w)", text) is not None


def column(path: str, old: str, docs: dict[str, str]) -> str:
    """The "discussed in" cell for the results file `path`; `old` is its cell today."""
    cited = [f"[{doc}](../../{doc})" for doc, text in docs.items() if cites(text, path)]
    for other in CODE.findall(old):  # non-Markdown files the row names (a policy.json)
        target = ROOT / other
        if not other.endswith(".md") and target.is_file() and cites(target.read_text(), path):
            cited.append(f"`{other}`")
    return ", ".join(cited) or NONE


def rewrite(text: str, docs: dict[str, str]) -> str:
    lines = []
    for line in text.splitlines():
        m = ROW.match(line)
        if m:
            path, what, old = m.groups()
            line = f"| `{path}` | {what} | {column(path, old, docs)} |"
        lines.append(line)
    return "\n".join(lines) + ("\n" if text.endswith("\n") else "")


def main() -> None:
    text = INDEX.read_text()
    new = rewrite(text, documents())
    if new != text:
        INDEX.write_text(new)
    changed = sum(a != b for a, b in zip(text.splitlines(), new.splitlines()))
    print(f"{INDEX.relative_to(ROOT)}: {changed} rows rewritten")


if __name__ == "__main__":
    main()
