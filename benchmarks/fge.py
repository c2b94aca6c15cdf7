"""FGE speed on the six real depth images (8 rotations, top 10).

Each image: loaded once, FGE run once to warm up, then timed over several repetitions.
Prints one line per image and, last, `fge_median_ms=<median over images of the per-image medians>`.

    .venv/bin/python benchmarks/fge.py [--repeats N] [--images DIR]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from core.depth_images import load_height_png
from policy.fge import FgeParams, detect_grasps

# public data kept outside the repository, next to it
DEFAULT_IMAGES = Path(__file__).resolve().parents[2] / "shared" / "data" / "real-depth"


def time_image(path: Path, params: FgeParams, repeats: int) -> tuple[float, list[float], int]:
    frame = load_height_png(path)
    grasps = detect_grasps(frame, params)  # warm-up
    times_ms = []
    for _ in range(repeats):
        start = time.perf_counter()
        detect_grasps(frame, params)
        times_ms.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times_ms), times_ms, len(grasps)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20, help="timed runs per image (default 20)")
    parser.add_argument("--images", type=Path, default=DEFAULT_IMAGES, help=f"folder of depth*.png ({DEFAULT_IMAGES})")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    paths = sorted(args.images.glob("depth*.png")) if args.images.is_dir() else []
    if not paths:
        sys.exit(
            f"benchmarks/fge.py: no depth*.png in {args.images}: the real depth images are public data "
            f"kept outside the repository (expected in <repo>/../shared/data/real-depth/)"
        )

    params = FgeParams(n_rotations=8, top_k=10)
    medians = []
    for path in paths:
        median_ms, times_ms, n_grasps = time_image(path, params, args.repeats)
        medians.append(median_ms)
        spread = f"min {min(times_ms):.1f}, max {max(times_ms):.1f}, {args.repeats} runs"
        print(f"{path.name}: median {median_ms:.1f} ms ({spread}), {n_grasps} candidates")
    print(f"fge_median_ms={statistics.median(medians):.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
