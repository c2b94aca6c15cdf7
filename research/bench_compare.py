"""Two `cell bench --out` folders compared run by run (same method, setting and seed).

    .venv/bin/python -m research.bench_compare FIRST_DIR SECOND_DIR

After a change that should leave most runs alone (a physics fix that only acts in rare grasps, another torch
release under a learned policy), this tells which runs came out the same (the same attempts, outcomes and
fault) and lists the others with both results: a run's outcome is chaotic in its bins, so one changed grasp
changes every later attempt of that run.
"""

from __future__ import annotations

from cell.bench.records import read_records
from research.common import two_runs


def result(record: dict) -> tuple:
    """What a run came out as: attempts, successes, outcome counts and the fault's kind and phase."""
    summary, fault = record.get("summary") or {}, record.get("fault") or {}
    return (
        summary.get("attempts"),
        summary.get("successes"),
        tuple(sorted((summary.get("outcomes") or {}).items())),
        fault.get("kind"),
        fault.get("phase"),
        record.get("error"),
    )


def describe(record: dict) -> str:
    summary, fault = record.get("summary") or {}, record.get("fault")
    text = f"{summary.get('successes', '?')}/{summary.get('attempts', '?')}"
    if fault:
        text += f" ({fault['kind']} in {fault['phase']})"
    if record.get("error"):
        text += " (crashed)"
    return text


def compare(first: dict, second: dict) -> str:
    shared = sorted(set(first) & set(second), key=lambda k: (k[1], k[0], k[2]))
    if not shared:
        raise SystemExit("the two folders share no run (same method, setting and seed): nothing to compare")
    changed = [k for k in shared if result(first[k]) != result(second[k])]
    lines = [
        f"{len(shared)} runs in both folders: {len(shared) - len(changed)} came out the same, {len(changed)} did not"
    ]
    for key in changed:
        method, setting, seed = key
        lines.append(f"  {setting:<17} {method:<5} seed {seed}: {describe(first[key])} -> {describe(second[key])}")
    return "\n".join(lines)


def main(argv=None) -> None:
    records = []
    for folder in two_runs(__doc__, argv, "a `cell bench --out` folder"):
        found = read_records(folder)
        if not found:
            raise SystemExit(f"{folder} holds no bench runs (no runs.jsonl): give a `cell bench --out` folder")
        records.append(found)
    print(compare(*records))


if __name__ == "__main__":
    main()
