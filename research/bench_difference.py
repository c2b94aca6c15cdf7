"""The gap in success rate between two methods of `cell bench` runs, with a bootstrap interval over the seeds.

    .venv/bin/python -m research.bench_difference FM DL --setting consecutive-15 \
        --runs DIR [DIR ...]

A cell's success rate pools its runs' picks (successes / placing attempts), and the picks of one run are not
independent: a tangled bin fails several in a row, and one seed gives both methods the same bins. So the
interval resamples whole seeds (the seeds both methods ran), each drawn seed bringing both methods' runs, and
pools again. Several `--runs` folders may be given; where two hold the same run, the first one listed is taken.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from cell.bench.records import RECORDS_FILE, read_records


def finished(record: dict) -> bool:
    return bool(record.get("summary")) and not record.get("error")


def records_of(folders: list[Path]) -> dict[tuple[str, str, int], dict]:
    """Every run record of the folders, read once; where two hold the same run, the first folder's that finished."""
    merged: dict[tuple[str, str, int], dict] = {}
    for folder in folders:
        for key, record in read_records(folder).items():
            if key not in merged or not finished(merged[key]):
                merged[key] = record
    return merged


def picks_by_seed(runs: dict[tuple[str, str, int], dict], method: str, setting: str) -> dict[int, tuple[int, int]]:
    """{seed: (successes, placing attempts)} of a method's finished runs in one setting."""
    return {
        seed: (int(r["summary"]["successes"]), int(r["summary"]["placing_attempts"]))
        for (m, s, seed), r in runs.items()
        if m == method and s == setting and finished(r)
    }


def pooled_rates(picks: np.ndarray) -> np.ndarray:
    """picks: (..., n, 2) successes and placing attempts -> (...) pooled success rates (NaN without attempts)."""
    successes, attempts = picks[..., 0].sum(axis=-1), picks[..., 1].sum(axis=-1)
    return np.divide(successes, attempts, out=np.full(np.shape(attempts), np.nan), where=attempts > 0)


def rate_difference(
    first: dict[int, tuple[int, int]], second: dict[int, tuple[int, int]], draws: int = 20000, seed: int = 0
) -> dict:
    """The pooled success rate of `first` minus that of `second` over the seeds both hold, with a 95 % interval
    from resampling those seeds (both methods' runs of a drawn seed together)."""
    seeds = sorted(set(first) & set(second))
    if not seeds:
        raise ValueError("the two methods share no seed: nothing to compare")
    a = np.array([first[s] for s in seeds], float)
    b = np.array([second[s] for s in seeds], float)
    drawn = np.random.default_rng(seed).integers(0, len(seeds), (draws, len(seeds)))
    samples = pooled_rates(a[drawn]) - pooled_rates(b[drawn])
    samples = samples[np.isfinite(samples)]
    low, high = np.quantile(samples, [0.025, 0.975])
    first_rate, second_rate = float(pooled_rates(a)), float(pooled_rates(b))
    return {
        "seeds": seeds,
        "first_rate": first_rate,
        "second_rate": second_rate,
        "difference": first_rate - second_rate,
        "low": float(low),
        "high": float(high),
        "samples": samples,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("first", help="method whose rate comes first (e.g. FM)")
    parser.add_argument("second", help="method subtracted (e.g. DL)")
    parser.add_argument("--setting", required=True, help="bench column, e.g. consecutive-15")
    parser.add_argument("--runs", type=Path, nargs="+", required=True, help="cell bench --out folder(s)")
    parser.add_argument(
        "--target",
        type=float,
        default=None,
        help="also print the share of draws at or above this difference, in points (e.g. 25)",
    )
    parser.add_argument("--draws", type=int, default=20000)
    args = parser.parse_args(argv)
    for folder in args.runs:
        if not (folder / RECORDS_FILE).is_file():
            parser.error(f"{folder} holds no {RECORDS_FILE}: give a cell bench --out folder")
    runs = records_of(args.runs)
    first = picks_by_seed(runs, args.first, args.setting)
    second = picks_by_seed(runs, args.second, args.setting)
    try:
        result = rate_difference(first, second, args.draws)
    except ValueError as error:
        parser.error(
            f"{args.first} ({len(first)} runs) and {args.second} ({len(second)} runs) at {args.setting}: {error}"
        )
    seeds = result["seeds"]
    print(
        f"{args.setting}, {len(seeds)} seeds both ran ({seeds[0]}-{seeds[-1]}): {args.first} "
        f"{100 * result['first_rate']:.1f} %, {args.second} {100 * result['second_rate']:.1f} %"
    )
    print(
        f"{args.first} - {args.second}: {100 * result['difference']:+.1f} points, 95 % interval "
        f"{100 * result['low']:+.1f} to {100 * result['high']:+.1f} (bootstrap over seeds, {args.draws} draws)"
    )
    if args.target is not None:
        share = float(np.mean(result["samples"] >= args.target / 100))
        print(f"draws at or above {args.target:+.1f} points: {100 * share:.0f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
