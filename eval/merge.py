"""`python -m eval.merge`: one experiment's parts, run with disjoint --conditions, as one result.

    python -m eval.merge results/part1/compensators results/part2/compensators --out results/all

A long experiment split over several runs (one device call each, e.g. `bash benchmarks/gpu_sweeps.sh
compensators@payload_19kg compensators@payload_10kg ...`) leaves one results.json per part. Robot i
of every condition starts from the same reset key whatever batch it ran in (eval/batch.py: paired
robots), so the parts' rows are the rows one run of all their conditions gives. This writes
OUT/NAME/results.json (the parts' rows, in the experiment's condition order; settings.only the
union, settings.wall_s the sum, settings.parts each part's path, conditions and wall time) and
table.md. An experiment whose report reads only the rows (`Experiment.rows_report`: compensators)
gets its report too; the others' figures need the rollouts' traces, which results.json does not
keep, and table.md says so.

The parts must agree on everything but their conditions: the experiment, robots, seconds, seed,
variant, policy, settings overrides, fall rule and device kind; a (condition, mode) row in two parts
is an error. Each refusal is one line naming the part and the field.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import tyro

from eval import io, registry, runner
from eval.conditions import base_name

# settings every part must share (the device is compared by its kind and count, not its versions)
SHARED = ("seconds", "num_robots", "seed", "variant", "policy", "rl2ac_settings", "keep_modes", "fall_height", "paper")


def _device_key(settings: dict):
    d = settings.get("device") or {}
    return (d.get("platform"), d.get("device_kind"), d.get("device_count", 1))


def load_part(path) -> tuple[Path, dict]:
    """(results.json's path, its payload) for a results.json or a folder holding one; one-line errors."""
    p = Path(path)
    f = p / "results.json" if p.is_dir() else p
    if not f.is_file():
        raise ValueError(f"{path}: no results.json there; pass a results.json or the folder "
                         "`python -m eval` wrote it in (OUT/NAME)")
    try:
        payload = json.loads(f.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"{f}: not a readable results.json ({e}); rerun that part") from None
    if not isinstance(payload, dict) or "rows" not in payload or "settings" not in payload:
        raise ValueError(f"{f}: not a results.json of `python -m eval` (no rows or settings)")
    return f, payload


def merge(parts: list[tuple[Path, dict]]) -> dict:
    """The merged payload of `parts` [(path, results.json payload)], checked (module doc)."""
    if len(parts) < 2:
        raise ValueError("eval.merge needs at least two parts (results.json files or their folders)")
    (f0, p0) = parts[0]
    name = p0.get("experiment")
    if name not in registry.REGISTRY or registry.REGISTRY[name].conditions is None:
        raise ValueError(f"{f0}: experiment {name!r} is not a sweep experiment of python -m eval "
                         f"(one of {', '.join(n for n, e in registry.REGISTRY.items() if e.conditions)})")
    exp = registry.REGISTRY[name]
    s0 = p0["settings"]
    seen: dict[tuple, Path] = {}
    for f, p in parts:
        if p.get("experiment") != name:
            raise ValueError(f"{f}: experiment {p.get('experiment')!r}, but {f0} is {name!r}; merge one experiment's parts")
        for key in SHARED:
            if p["settings"].get(key) != s0.get(key):
                raise ValueError(f"{f}: settings.{key} is {p['settings'].get(key)!r}, {f0} has {s0.get(key)!r}; "
                                 "merge parts of one run configuration only")
        if _device_key(p["settings"]) != _device_key(s0):
            raise ValueError(f"{f}: ran on {_device_key(p['settings'])}, {f0} on {_device_key(s0)}; "
                             "a merged table would mix devices")
        for r in p["rows"]:
            key = (r["condition"], r["mode"])
            if key in seen:
                raise ValueError(f"{f}: row {key[0]} / {key[1]} is also in {seen[key]}; merge parts with disjoint --conditions")
            seen[key] = f
    order = {c: i for i, c in enumerate(runner.condition_names(exp))}

    def first(part):
        rows = part[1]["rows"]
        return min((order.get(base_name(r["condition"]), len(order)) for r in rows), default=len(order))

    ordered = sorted(parts, key=first)  # stable: parts of equal rank keep their given order
    rows = [r for _, p in ordered for r in p["rows"]]
    only = [p["settings"].get("only") or ",".join(dict.fromkeys(base_name(r["condition"]) for r in p["rows"]))
            for _, p in ordered]
    settings = dict(s0, only=",".join(only), wall_s=round(sum(p["settings"].get("wall_s") or 0.0 for _, p in ordered), 2),
                    parts=[{"path": str(f), "conditions": o, "wall_s": p["settings"].get("wall_s")}
                           for (f, p), o in zip(ordered, only)])
    return {"experiment": name, "rows": rows, "settings": settings}


def write(payload: dict, out) -> Path:
    """OUT/NAME/results.json and table.md (with the report where it reads only rows); returns OUT/NAME."""
    exp = registry.REGISTRY[payload["experiment"]]
    folder = Path(out) / exp.name
    io.write_json(folder / "results.json", payload)
    if exp.rows_report:
        extra = exp.report(None, payload["rows"], folder) or []
    else:
        extra = ["", "(Merged by eval.merge: this experiment's figures and CSVs need the rollouts' traces, "
                 "which results.json does not keep; they are in each part's folder.)"]
    parts = "; ".join(f"{p['conditions']} ({p['wall_s']} s)" for p in payload["settings"]["parts"])
    io.write_text(folder / "table.md", runner.table_md(exp, payload["rows"], payload["settings"], extra,
                                                      note=f"Merged from {len(payload['settings']['parts'])} runs: {parts}."))
    return folder


@dataclasses.dataclass(frozen=True)
class Args:
    parts: tyro.conf.Positional[tuple[str, ...]]
    """results.json files, or the OUT/NAME folders `python -m eval` wrote them in (at least two)."""
    out: str = "results"
    """Output directory; the merged result goes to OUT/NAME/."""


def main(argv=None) -> int:
    args = tyro.cli(Args, args=argv)
    try:
        folder = write(merge([load_part(p) for p in args.parts]), args.out)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {folder}/ (results.json, table.md)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
