"""Apply benchmarks/results/MOVES.tsv (old path -> new path, one move a line): `git mv` each file
still at its old path, then rewrite every mention of an old path, or of an old file name, in the
repository's tracked text files (Markdown, Python, shell, TOML) to the new path.

    python benchmarks/results/moves.py            # from the repository root; safe to rerun
"""

from __future__ import annotations

import pathlib
import re
import subprocess

ROOT = pathlib.Path(__file__).resolve().parents[2]
MAP = pathlib.Path(__file__).with_name("MOVES.tsv")
TEXT = (".md", ".py", ".sh", ".toml")


def moves() -> list[tuple[str, str]]:
    lines = MAP.read_text().splitlines()[1:]
    return [tuple(line.split("\t")) for line in lines if line.strip()]


def main() -> None:
    pairs = moves()
    for old, new in pairs:
        if (ROOT / old).exists() and not (ROOT / new).exists():
            (ROOT / new).parent.mkdir(parents=True, exist_ok=True)
            subprocess.run(["git", "mv", old, new], cwd=ROOT, check=True)
    # longest names first, so that no name is replaced inside a longer one
    names = sorted(((pathlib.PurePath(o).name, n) for o, n in pairs), key=lambda p: -len(p[0]))
    pattern = re.compile(r"(?<![\w./-])(?:benchmarks/results/)?(" + "|".join(re.escape(n) for n, _ in names) + r")(?![\w.-])")
    new_of = dict(names)
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, check=True, capture_output=True, text=True).stdout.split()
    for rel in tracked:
        if not rel.endswith(TEXT) or rel.startswith("benchmarks/results/"):
            continue
        path = ROOT / rel
        if not path.is_file():
            continue
        text = path.read_text()
        fixed = pattern.sub(lambda m: new_of[m.group(1)], text)
        if fixed != text:
            path.write_text(fixed)
            print("rewrote", rel)


if __name__ == "__main__":
    main()
