"""`cell collect` and `cell train`: the learned policy's data collection and training subcommands."""

from __future__ import annotations

import dataclasses
import sys

from policy.asp_model import BACKBONES
from policy.collection_policy import ACTION_MODES, GRASP_MODES

COMMANDS = ("collect", "train")


def add_learning_commands(commands) -> None:
    collect = commands.add_parser("collect", help="run the cell and record every attempt as an ASP training sample")
    collect.add_argument("--config", help="TOML config file (defaults for every key not in it)")
    collect.add_argument(
        "--backend",
        choices=("fake", "sim"),
        help="the cell to collect on (default: the config's, the simulated cell); "
        "for fully labelled sim data see `cell datagen`",
    )
    collect.add_argument(
        "--objects",
        type=int,
        nargs="+",
        default=[6, 10, 12, 18],
        help="bin sizes, one consecutive task each in turn (default: the paper's 6 10 12 18)",
    )
    collect.add_argument(
        "--actions",
        choices=ACTION_MODES,
        default="cycle",
        help="cycle through the seven actions, or draw one at random per attempt",
    )
    collect.add_argument(
        "--grasps",
        choices=GRASP_MODES,
        default="random",
        help="random one of the FGE candidates (default: the learned policy chooses among "
        "them, so the data must show them) or always the best",
    )
    collect.add_argument("--attempts", type=int, required=True, help="stop after this many recorded attempts")
    collect.add_argument("--out", required=True, help="data set folder (created, or appended to)")
    collect.add_argument("--seed", type=int, help="seed of the first bin (default 100000: not the benchmark bins)")

    train = commands.add_parser("train", help="train the ASP model on a data set folder")
    train.add_argument(
        "--data",
        required=True,
        nargs="+",
        metavar="DIR",
        help="data set folder(s) (from `cell collect`, `cell datagen` or the real importer); "
        "several are trained on as one",
    )
    train.add_argument("--out", required=True, help="folder for checkpoints, report.md, learning_curve.png")
    train.add_argument(
        "--active-learning",
        action="store_true",
        help="the paper's Algorithm 1 (writes im.pt and fm.pt) instead of one fit (model.pt)",
    )
    train.add_argument("--backbone", choices=BACKBONES, default="compact")
    train.add_argument("--epochs", type=int, help="epochs of the plain fit and of the initial model")
    train.add_argument("--fine-tune-epochs", type=int, help="epochs per active-learning round")
    train.add_argument("--rounds", type=int, help="at most this many fine-tuning rounds")
    train.add_argument("--ratio", type=float, help="transfer ratio r (default 0.4)")
    train.add_argument("--batch-size", type=int)
    train.add_argument("--lr", type=float, help="learning rate of the plain fit and the initial model")
    train.add_argument(
        "--p-thld",
        type=float,
        help="Module III threshold used to judge logical samples (default: "
        "each model's own, tuned on fully labelled validation scenes; 0.5 without them)",
    )
    train.add_argument(
        "--seed-p-thld",
        type=float,
        help="threshold of the seed set's optimal action per clutter (default: --p-thld, else 0.5)",
    )
    train.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto")
    train.add_argument("--threads", type=int, help="CPU threads for torch (default: one per core)")
    train.add_argument("--imagenet-weights", help="resnet50: local torchvision ImageNet state dict (never downloaded)")
    train.add_argument("--seed", type=int)
    train.add_argument("--resume", action="store_true", help="continue from OUT/state.pt after the last epoch done")


def run_learning_command(args) -> int:
    from cell.cli import EXIT_OK, EXIT_USAGE

    if args.command == "collect":
        return _collect(args, EXIT_OK)
    try:
        return _train(args, EXIT_OK)
    except (ValueError, FileNotFoundError, RuntimeError) as bad:
        print(f"train: {bad}", file=sys.stderr)
        return EXIT_USAGE


def _collect(args, ok: int) -> int:
    from cell.collect import DEFAULT_SEED, collect
    from cell.config import load_config

    config = load_config(args.config)
    if args.backend:
        config = dataclasses.replace(config, backend=dataclasses.replace(config.backend, name=args.backend)).validate()
    summary = collect(
        config,
        args.out,
        args.objects,
        args.attempts,
        actions=args.actions,
        grasps=args.grasps,
        seed=DEFAULT_SEED if args.seed is None else args.seed,
    )
    print(
        f"collected {summary.attempts} samples ({summary.successes} single picks) in {summary.tasks} tasks, "
        f"{summary.faults} stopped by faults, {summary.wall_s:.0f} s; data set {summary.out_dir}"
    )
    return ok


def _train(args, ok: int) -> int:
    from policy.training import TrainConfig, train_supervised

    changes = {
        "backbone": args.backbone,
        "device": args.device,
        "epochs": args.epochs,
        "fine_tune_epochs": args.fine_tune_epochs,
        "max_rounds": args.rounds,
        "transfer_ratio": args.ratio,
        "batch_size": args.batch_size,
        "learning_rate": args.lr,
        "p_thld": args.p_thld,
        "imagenet_weights": args.imagenet_weights,
        "seed": args.seed,
        "threads": args.threads,
        "seed_p_thld": args.seed_p_thld,
    }
    config = TrainConfig(**{k: v for k, v in changes.items() if v is not None})
    if args.active_learning:
        from policy.active_learning import train_active_learning

        rows = train_active_learning(args.data, args.out, config, resume=args.resume)
        print(
            f"active learning: {len(rows)} models; IM {args.out}/im.pt, FM {args.out}/fm.pt; "
            f"report {args.out}/report.md"
        )
    else:
        row = train_supervised(args.data, args.out, config, resume=args.resume)
        print(
            f"trained {args.out}/model.pt: validation accuracy {row['val_accuracy']:.1%}; report {args.out}/report.md"
        )
    return ok
