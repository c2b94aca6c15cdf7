"""Planning time of the learned policy on a CPU: one depth frame -> FGE -> ASP on 10 grasps x 7 actions -> pair.

    .venv/bin/python benchmarks/plan.py [--backbone compact|resnet50] [--model PATH] [--repeats 20]
                                        [--threads N] [--channels-last]

Per stage medians (FGE, normalisation, image encoding, pair scoring, Module III), the end-to-end
`AspPolicy.plan` median, and the speed-up of scoring all pairs with one image encoding over
scoring them pair by pair (a full forward pass per pair). The weights do not change the time:
without --model a randomly initialised network of the backbone is timed. Last line:
`plan_median_ms=<median>`.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import torch

from cell.experiment import configure
from cell.factory import bin_workspace, make_backend
from policy.asp_model import AspNet, grasp_features, load_model, observation_image
from policy.asp_policy import AspPolicy, AspScorer, choose_pair
from policy.baselines import detect_grasps_in


def timed(fn):
    started = time.perf_counter()
    out = fn()
    return out, (time.perf_counter() - started) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--backbone", choices=("compact", "resnet50"), default="compact")
    parser.add_argument("--model", help="a checkpoint (its backbone is used); default: random weights")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--pair-repeats", type=int, default=3, help="repeats of the slow pair-by-pair scoring")
    parser.add_argument("--threads", type=int, default=os.cpu_count())
    parser.add_argument(
        "--channels-last",
        choices=("auto", "on", "off"),
        default="auto",
        help="NHWC memory layout (auto: the scorer's default, on for resnet50)",
    )
    parser.add_argument("--objects", type=int, default=10)
    args = parser.parse_args()

    torch.set_num_threads(args.threads)
    config = configure(objects=args.objects)
    frame = make_backend(config, seed=0).camera.capture(3.0)
    fge, workspace = config.fge_params(), bin_workspace(config)
    if args.model:
        model, _ = load_model(args.model)
    else:
        torch.manual_seed(0)
        model = AspNet(args.backbone).eval()
    scorer = AspScorer(
        model, torch.device("cpu"), channels_last={"auto": None, "on": True, "off": False}[args.channels_last]
    )
    policy = AspPolicy(scorer, fge, workspace)

    stages = {k: [] for k in ("fge", "normalise", "encode", "score_pairs", "decide", "plan")}
    for repeat in range(args.repeats + 3):  # 3 warm-up runs (allocator, oneDNN primitives)
        grasps, t_fge = timed(lambda: detect_grasps_in(frame, fge, workspace))
        (image, crop), t_norm = timed(lambda: observation_image(frame, workspace))
        uv = torch.from_numpy(grasp_features(crop, [(g.u_px, g.v_px) for g in grasps]))
        with torch.inference_mode():
            x = scorer.model_input(torch.from_numpy(image))
            features, t_enc = timed(lambda: model.encode(x))
            index = torch.arange(7).repeat(len(grasps))
            _, t_pairs = timed(
                lambda: (
                    torch.sigmoid(
                        model.logits_from_features(
                            features.expand(len(index), -1), uv.repeat_interleave(7, dim=0), index
                        )
                    )
                    .view(-1, 7)
                    .numpy()
                )
            )
        scores = scorer.score_pairs(frame, workspace, [(g.u_px, g.v_px) for g in grasps])
        _, t_decide = timed(lambda: choose_pair(scores, [g.score for g in grasps]))
        plan, t_plan = timed(lambda: policy.plan(frame))
        if repeat >= 3:
            for key, value in zip(stages, (t_fge, t_norm, t_enc, t_pairs, t_decide, t_plan)):
                stages[key].append(value)

    pair_by_pair = []
    with torch.inference_mode():
        x = scorer.model_input(torch.from_numpy(image))
        for repeat in range(args.pair_repeats + 1):
            started = time.perf_counter()
            for g in range(len(grasps)):
                for a in range(7):
                    model(x, uv[g : g + 1], torch.tensor([a]))
            if repeat:
                pair_by_pair.append((time.perf_counter() - started) * 1e3)

    median = {k: statistics.median(v) for k, v in stages.items()}
    batch_ms = median["encode"] + median["score_pairs"]
    print(
        f"backbone {model.backbone}, {args.threads} threads, channels_last {scorer.channels_last}, "
        f"{len(grasps)} grasps x 7 actions, frame {frame.depth_m.shape[1]}x{frame.depth_m.shape[0]}, "
        f"{args.repeats} repeats (median ms)"
    )
    for key in ("fge", "normalise", "encode", "score_pairs", "decide"):
        print(f"  {key:12s} {median[key]:8.2f}")
    print(
        f"  {'plan':12s} {median['plan']:8.2f}   (AspPolicy.plan end to end; chose {plan.action.name} "
        f"at grasp #{plan.grasps.index(plan.grasp) + 1})"
    )
    pbp = statistics.median(pair_by_pair)
    print(
        f"pair by pair (70 forward passes): {pbp:.1f} ms vs one encoding + batch: {batch_ms:.1f} ms -> "
        f"{pbp / batch_ms:.1f}x faster"
    )
    print(f"plan_median_ms={median['plan']:.1f}")


if __name__ == "__main__":
    main()
