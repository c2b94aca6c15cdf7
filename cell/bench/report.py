"""The bench's outputs: table.md (the paper's layout), table.csv, runs.csv and table.png, and its progress line."""

from __future__ import annotations

import csv
import io
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cell.bench.paper import PAPER
from cell.bench.records import RECORDS_FILE
from cell.metrics import wilson_interval

if TYPE_CHECKING:  # annotations only
    from cell.bench.results import BenchResult


def run_line(record: dict) -> str:
    head = f"{record['method']} {record['setting']} seed {record['seed']}"
    if record["error"]:
        return f"{head}: CRASHED {record['error'].splitlines()[0]}"
    s = record["summary"]
    tail = f"; fault {s['fault']['kind']}" if s.get("fault") else ""
    return (
        f"{head}: {s['successes']}/{s['placing_attempts']} picks in {s['attempts']} attempts, "
        f"PPH {s['pph']:.0f}, bins {'/'.join(map(str, record['bin_sizes']))}, {record['wall_s']:.1f} s{tail}"
    )


def runs_per_value(cells: dict, key: str, missing: str) -> str:
    """ "value (n runs), ..." of one record field over every run of the table."""
    counts = Counter(r.get(key, missing) for cell in cells.values() for r in cell.runs)
    return ", ".join(f"{v} ({n} runs)" for v, n in counts.items())


CSV_FIELDS = (
    "method",
    "setting",
    "task",
    "objects",
    "seeds",
    "runs",
    "crashed_runs",
    "fault_runs",
    "attempts",
    "placing_attempts",
    "successes",
    "success_rate_pct",
    "success_rate_ci95_low_pct",
    "success_rate_ci95_high_pct",
    "pph",
    "avg_action_complexity",
    "cell_time_s",
    "wall_time_s",
    "paper_success_rate_pct",
    "paper_pph",
    "paper_avg_action_complexity",
)
RUN_FIELDS = (
    "method",
    "setting",
    "seed",
    "bin_sizes",
    "attempts",
    "placing_attempts",
    "successes",
    "pph",
    "cell_time_s",
    "wall_time_s",
    "stop_reason",
    "error",
)


def table_rows(result: BenchResult) -> list[dict]:
    """One dict per method x setting that ran, the CSV's fields."""
    rows = []
    for method in result.ran():
        for setting in result.protocol.settings:
            cell = result.cells[(method.label, setting.key)]
            p = cell.pooled()
            avg = p["avg_action_complexity"]
            paper = PAPER.get((method.label, setting.key))
            low, high = wilson_interval(p["successes"], p["placing_attempts"])
            rows.append(
                {
                    "method": method.label,
                    "setting": setting.key,
                    "task": setting.kind,
                    "objects": setting.objects,
                    "seeds": " ".join(str(r["seed"]) for r in cell.runs),
                    "runs": len(cell.runs),
                    "crashed_runs": len(cell.errors),
                    "fault_runs": sum(1 for s in cell.summaries if s.get("fault")),
                    "attempts": p["attempts"],
                    "placing_attempts": p["placing_attempts"],
                    "successes": p["successes"],
                    "success_rate_pct": round(100 * p["success_rate"], 1),
                    "success_rate_ci95_low_pct": round(100 * low, 1),
                    "success_rate_ci95_high_pct": round(100 * high, 1),
                    "pph": round(p["pph"], 1),
                    "avg_action_complexity": "" if avg is None else round(avg, 2),
                    "cell_time_s": round(sum(s["sim_time_s"] for s in cell.summaries), 1),
                    "wall_time_s": round(sum(r["wall_s"] for r in cell.runs), 1),
                    "paper_success_rate_pct": "" if paper is None else paper[0],
                    "paper_pph": "" if paper is None else paper[1],
                    "paper_avg_action_complexity": "" if paper is None or paper[2] is None else paper[2],
                }
            )
    return rows


def sr_pph(success_rate_pct: float, pph: float) -> str:
    """A table cell: success rate % / PPH, as the markdown shows it."""
    return f"{success_rate_pct:.1f} / {pph:.0f}"


def write_outputs(result: BenchResult) -> None:
    rows = table_rows(result)
    _write_csv(result.out_dir / "table.csv", CSV_FIELDS, rows)
    _write_csv(result.out_dir / "runs.csv", RUN_FIELDS, _run_rows(result))
    (result.out_dir / "table.md").write_text(markdown(result, rows))
    plot(result.out_dir / "table.png", result, rows)


def _write_csv(path: Path, fields, rows) -> None:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


def _run_rows(result: BenchResult) -> list[dict]:
    rows = []
    for method in result.ran():
        for setting in result.protocol.settings:
            for r in result.cells[(method.label, setting.key)].runs:
                s = r["summary"] or {}
                rows.append(
                    {
                        "method": r["method"],
                        "setting": r["setting"],
                        "seed": r["seed"],
                        "bin_sizes": " ".join(map(str, r["bin_sizes"])),
                        "attempts": s.get("attempts", ""),
                        "placing_attempts": s.get("placing_attempts", ""),
                        "successes": s.get("successes", ""),
                        "pph": s.get("pph", ""),
                        "cell_time_s": s.get("sim_time_s", ""),
                        "wall_time_s": round(r["wall_s"], 2),
                        "stop_reason": s.get("stop_reason", ""),
                        "error": (r["error"] or "").splitlines()[0] if r["error"] else "",
                    }
                )
    return rows


def markdown(result: BenchResult, rows: list[dict]) -> str:
    by_cell = {(r["method"], r["setting"]): r for r in rows}
    settings = result.protocol.settings
    header = "| Method | " + " | ".join(f"{s.kind} {s.objects}" for s in settings) + " |"
    rule = "|---|" + "---|" * len(settings)
    out = io.StringIO()
    w = out.write
    w(f"# Table V on the {result.backend} backend ({result.protocol.name} protocol)\n\n")
    w(
        "Success rate % / PPH, pooled over the seeds. Below each of our rows, the paper's (real NEXTAGE "
        "cell); `-` where the paper has no number.\n\n"
    )
    w(header + "\n" + rule + "\n")
    for method in result.protocol.methods:
        if method.label in result.skipped:
            w(f"| {method.label} | " + " | ".join("not run" for _ in settings) + " |\n")
        else:
            w(f"| {method.label} | " + " | ".join(_md_cell(by_cell[(method.label, s.key)]) for s in settings) + " |\n")
        w(
            f"| {method.label} (paper) | "
            + " | ".join(
                sr_pph(*PAPER[(method.label, s.key)][:2]) if (method.label, s.key) in PAPER else "-" for s in settings
            )
            + " |\n"
        )
    w(
        "\nSuccesses / placing attempts (attempts), the success rate's 95 % interval (Wilson), average action "
        "complexity A:\n\n"
    )
    w(header + "\n" + rule + "\n")
    for method in result.ran():
        cells = []
        for s in settings:
            r = by_cell[(method.label, s.key)]
            if r["runs"] == 0:
                cells.append("no run")
                continue
            avg = "-" if r["avg_action_complexity"] == "" else f"{r['avg_action_complexity']:.1f}"
            interval = f"{r['success_rate_ci95_low_pct']:.0f}-{r['success_rate_ci95_high_pct']:.0f} %"
            cells.append(f"{r['successes']}/{r['placing_attempts']} ({r['attempts']}), {interval}, A {avg}")
        w(f"| {method.label} | " + " | ".join(cells) + " |\n")
    w("\n## Notes\n\n")
    w(f"- {result.protocol.describe()}.\n")
    w(
        "- Consecutive: the bin is emptied (or the run stops at its attempt limit); randomized: the bin is "
        "reloaded after every attempt to a size drawn from the range (sizes per run in runs.csv).\n"
    )
    w(
        "- PPH: successful picks per hour of the cell's clock: simulated motion time plus the capture and "
        "planning time measured on the wall clock. Every method sees the same bins for a seed.\n"
    )
    for note in result.notes:
        w(f"- {note}.\n")
    for label, why in result.skipped.items():
        w(f"- {label} skipped: {why}.\n")
    crashed = [(c.method.label, c.setting.key, e.splitlines()[0]) for c in result.cells.values() for e in c.errors]
    for label, key, first_line in crashed:
        w(f"- {label} {key}: a run crashed ({first_line}); the cell pools the others (`!`).\n")
    faults = [
        (c.method.label, c.setting.key, s["fault"]["kind"])
        for c in result.cells.values()
        for s in c.summaries
        if s.get("fault")
    ]
    if faults:
        w(
            f"- {len(faults)} run(s) stopped on a fault (their attempts count): "
            + ", ".join(f"{a} {b} {k}" for a, b, k in faults)
            + ".\n"
        )
    ran_now = sum(len(c.runs) for c in result.cells.values()) - result.taken
    earlier = f"; {result.taken} runs taken from {RECORDS_FILE}, run earlier" if result.taken else ""
    w(
        f"- Wall time {result.wall_s:.0f} s for the {ran_now} runs run now{earlier} (table.csv's wall_time_s sums "
        f"its runs' wall times).\n"
    )
    return out.getvalue()


def _md_cell(row: dict) -> str:
    if row["runs"] == row["crashed_runs"]:
        text = "no run"
    elif row["attempts"] == 0:
        text = "no attempt"  # every run stopped before its first attempt (a fault: see the notes)
    else:
        text = sr_pph(row["success_rate_pct"], row["pph"])
    return text + (" !" if row["crashed_runs"] else "")


def plot(path: Path, result: BenchResult, rows: list[dict]) -> None:
    """Grouped bars per setting, one bar per method; the paper's value as a black tick on its bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    settings = result.protocol.settings
    methods = result.ran()
    by_cell = {(r["method"], r["setting"]): r for r in rows}
    fig, axes = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True)
    x = np.arange(len(settings))
    width = 0.8 / max(1, len(methods))
    for ax, key, paper_index, ylabel in (
        (axes[0], "success_rate_pct", 0, "success rate %"),
        (axes[1], "pph", 1, "PPH"),
    ):
        for i, method in enumerate(methods):
            offsets = x - 0.4 + width * (i + 0.5)
            ax.bar(offsets, [by_cell[(method.label, s.key)][key] for s in settings], width, label=method.label)
            paper = [
                (o, PAPER[(method.label, s.key)][paper_index])
                for o, s in zip(offsets, settings)
                if (method.label, s.key) in PAPER
            ]
            if paper:
                labelled = "paper" in ax.get_legend_handles_labels()[1]
                ax.scatter(
                    *zip(*paper), marker="_", s=180, color="black", zorder=3, label=None if labelled else "paper"
                )
        ax.set_ylabel(ylabel)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylim(0, 105)
    axes[1].set_xticks(x, [f"{s.kind}\n{s.objects}" for s in settings])
    fig.suptitle(
        f"Table V on the {result.backend} backend ({result.protocol.name}; seeds "
        f"{' '.join(map(str, result.protocol.seeds))}); black ticks: the paper"
    )
    fig.legend(
        *axes[0].get_legend_handles_labels(),
        loc="upper center",
        ncol=len(methods) + 1,
        fontsize=9,
        bbox_to_anchor=(0.5, 0.955),
        frameon=False,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    fig.savefig(path, dpi=110)
    plt.close(fig)
