"""Learning curves of training runs: `python -m train.curves RUN_DIR [RUN_DIR ...] [--out PNG]`.

Reads each RUN_DIR/metrics.jsonl (or a metrics file named as RUN_DIR: .jsonl or .jsonl.gz) (written by `python -m train`; on a resumed run the later row of
an iteration wins, and the episode figures of the first episodes after each resume are left out:
`after_resumes`) and plots, against env steps: the episode reward, vx at the (0.5, 0, 0) command
and the fall rate of the walking check (train/evaluate.py), and the CENet's KL per latent
dimension and v̂'s explained variance. Several runs (e.g. two trainer settings) share the panels,
one line each (`--labels`), and get a table beside the plot: each run's walking check, episode
reward and trainer wall time at the same env steps (`--at-steps`, in millions; a value logged
more than 2% earlier says where from), written as Markdown (`--table`, default the PNG's name
with .md; the PNG defaults to learning_curves.png here) and printed.
"""

from __future__ import annotations

import gzip
import json
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from eval import io  # noqa: E402  (atomic writers)

PANELS = (
    ("episode/reward", "episode reward"),
    ("walk/vx05/vx", "vx at cmd 0.5 m/s"),
    ("walk/vx05/fall", "fall rate at cmd 0.5"),
    ("cenet/kl_per_dim", "CENet KL / latent dim (nats)"),
    ("cenet/velocity_r2", "v̂ explained variance"),
)
# plotted too when the run logged it (terrain runs with the curriculum)
TERRAIN_PANEL = ("terrain/level", "terrain curriculum: mean level")


def read_rows(run_dir: str | pathlib.Path) -> list[dict]:
    """metrics.jsonl rows, one per iteration (the last written), ordered by iteration. run_dir is
    a `python -m train` output folder or such a metrics file itself (.jsonl, or .jsonl.gz as kept
    under benchmarks/results/)."""
    path = pathlib.Path(run_dir)
    path = path / "metrics.jsonl" if path.is_dir() or not path.name.endswith((".jsonl", ".jsonl.gz")) else path
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: is {run_dir} a `python -m train` output folder?")
    rows = {}
    text = gzip.decompress(path.read_bytes()).decode() if path.name.endswith(".gz") else path.read_text()
    for line in text.splitlines():
        if line.strip():
            row = json.loads(line)
            rows[row.get("iteration", row["env_steps"])] = row
    return after_resumes([rows[k] for k in sorted(rows)])


RECOVERED = 0.95  # of the episode length logged just before a resume
MAX_MASKED_ROWS = 10  # rows after a resume whose episode figures may be left out, at most


def after_resumes(rows: list[dict]) -> list[dict]:
    """rows without the episode/* figures of the first episodes after each resume.

    A resumed run resets its envs (their states are not checkpointed), so until the robots have
    run a full episode again only episodes cut short end, and the episode reward and length dip
    (2.0 against 25 four iterations after a resume at 574.5M env steps). A resume is a row whose
    `elapsed_s` (seconds since its own run began) is below the row's before; from it on, rows
    lose their episode/* keys until the episode length is back to RECOVERED of the length before
    the resume (MAX_MASKED_ROWS rows at most, so a policy that got worse still shows).
    """
    out, before, left = [], None, 0
    for prev, row in zip([None, *rows[:-1]], rows):
        if prev is not None and "elapsed_s" in row and "elapsed_s" in prev and row["elapsed_s"] < prev["elapsed_s"]:
            before, left = prev.get("episode/length"), MAX_MASKED_ROWS
        if left and before is not None and row.get("episode/length", before) < RECOVERED * before:
            row, left = {k: v for k, v in row.items() if not k.startswith("episode/")}, left - 1
        else:
            left = 0
        out.append(row)
    return out


def panels_of(rows: list[dict]) -> tuple[tuple[str, str], ...]:
    """PANELS, and the terrain level when a row has it (flat runs log 0: left out)."""
    terrain = any(r.get(TERRAIN_PANEL[0], 0.0) for r in rows)
    return PANELS + ((TERRAIN_PANEL,) if terrain else ())


def plot(rows: list[dict] | dict[str, list[dict]], out: str | pathlib.Path, title: str = "") -> None:
    """One run's rows, or {label: rows} for several runs on the same panels."""
    runs = rows if isinstance(rows, dict) else {"": rows}
    panels = panels_of([r for run in runs.values() for r in run])
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.2))
    for ax, (key, label) in zip(axes, panels):
        for name, run in runs.items():
            pts = [(r["env_steps"] / 1e6, r[key]) for r in run if key in r]
            if pts:
                x, y = zip(*pts)
                ax.plot(x, y, marker="." if len(pts) < 40 else None, label=name or None)
        if len(runs) > 1 and ax is axes[0]:
            ax.legend(fontsize=8)
        if key == "walk/vx05/vx":
            ax.axhline(0.5, color="grey", lw=0.8, ls="--")
        ax.set_xlabel("env steps (M)")
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


# the table's columns: (metrics.jsonl key, header, format)
TABLE = (
    ("walk/vx05/vx", "vx at cmd 0.5", "{:.3f}"),
    ("walk/vx05/fall", "falls at 0.5", "{:.2f}"),
    ("walk/vx02/vx", "vx at cmd 0.2", "{:.3f}"),
    ("episode/reward", "episode reward", "{:.2f}"),
    ("wall_time_s", "trainer wall (s)", "{:.0f}"),
)


def at_steps(rows: list[dict], key: str, steps: float) -> tuple[float, float] | None:
    """(env steps, value) of the last row at or before `steps` that logged `key`; None if none."""
    pts = [(r["env_steps"], r[key]) for r in rows if key in r and r["env_steps"] <= steps]
    return pts[-1] if pts else None


def compare_table(runs: dict[str, list[dict]], steps_m: tuple[float, ...]) -> str:
    """Markdown: one row per (env steps, run), each column the last logged value at or before it."""
    head = "| env steps | run | " + " | ".join(h for _, h, _ in TABLE) + " |"
    lines = [head, "|" + "---:|" * 2 + "---:|" * len(TABLE)]
    for m in steps_m:
        for name, rows in runs.items():
            if not rows or rows[-1]["env_steps"] < m * 1e6 * 0.98 or rows[0]["env_steps"] > m * 1e6 * 1.02:
                continue  # the run never got this far, or logged nothing this early
            cells = []
            for key, _, fmt in TABLE:
                got = at_steps(rows, key, m * 1e6 * 1.02)  # a logged point within 2% counts as this one
                if got is None:
                    cells.append("-")
                else:  # an older point says where it is from (checks logged every K iterations)
                    when = "" if got[0] >= m * 1e6 * 0.98 else f" (at {got[0] / 1e6:.3g}M)"
                    cells.append(fmt.format(got[1]) + when)
            label = name.replace("|", "\\|")
            lines.append(f"| {m:g}M | {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    usage = ("usage: python -m train.curves RUN_DIR [RUN_DIR ...] [--labels NAME ...] [--out PNG] "
             "[--table MD] [--at-steps M ...]")
    options = {"--labels": [], "--out": [], "--table": [], "--at-steps": []}
    run_dirs, current = [], None
    for a in argv:
        if a in options:
            current = options[a]
        elif a.startswith("-"):
            print(f"error: unknown option {a}\n{usage}", file=sys.stderr)
            return 2
        else:
            (run_dirs if current is None else current).append(a)
    if not run_dirs:
        print(usage, file=sys.stderr)
        return 2
    labels = options["--labels"] or [str(d) for d in run_dirs]
    if (len(labels) != len(run_dirs) or len(set(labels)) != len(labels) or len(options["--out"]) > 1
            or len(options["--table"]) > 1):
        print(f"error: give one --labels name per RUN_DIR ({len(run_dirs)}), each its own, and at most "
              f"one --out and --table\n{usage}", file=sys.stderr)
        return 2
    try:
        steps_m = tuple(float(m) for m in options["--at-steps"]) or (25, 50, 100, 200, 400, 576)
    except ValueError:
        print(f"error: --at-steps takes env steps in millions, e.g. 50 576; got {options['--at-steps']}",
              file=sys.stderr)
        return 2
    first = pathlib.Path(run_dirs[0])
    default_out = ((first / "learning_curve.png" if first.is_dir() else first.parent / "learning_curve.png")
                   if len(run_dirs) == 1 else "learning_curves.png")
    out = options["--out"][0] if options["--out"] else str(default_out)
    try:
        runs = {label: read_rows(d) for label, d in zip(labels, run_dirs)}
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if len(runs) == 1:
        plot(next(iter(runs.values())), out, title=str(run_dirs[0]))
        print(out)
        return 0
    plot(runs, out, title=" vs ".join(labels))
    table = compare_table(runs, steps_m)
    table_path = pathlib.Path(options["--table"][0] if options["--table"] else pathlib.Path(out).with_suffix(".md"))
    io.write_text(table_path, table)  # atomic: a reader never sees half a table
    print(table, end="")
    print(out)
    print(table_path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
