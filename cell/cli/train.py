"""`cell train`: train the ASP model on data set folders, one fit or the paper's active learning."""

from __future__ import annotations

import sys

from cell.cli.exit_codes import EXIT_OK, EXIT_USAGE
from cell.progress import command_progress
from policy.asp_model import BACKBONES


def add_parser(commands) -> None:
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
    train.set_defaults(handler=handle)


def handle(args) -> int:
    try:
        return _train(args)
    except (ValueError, FileNotFoundError, RuntimeError) as bad:
        print(f"train: {bad}", file=sys.stderr)
        return EXIT_USAGE


def _train(args) -> int:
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

        with command_progress("batch") as progress:
            rows = train_active_learning(args.data, args.out, config, progress=progress, resume=args.resume)
        print(
            f"active learning: {len(rows)} models; IM {args.out}/im.pt, FM {args.out}/fm.pt; "
            f"report {args.out}/report.md"
        )
    else:
        with command_progress("batch") as progress:
            row = train_supervised(args.data, args.out, config, progress=progress, resume=args.resume)
        print(
            f"trained {args.out}/model.pt: validation accuracy {row['val_accuracy']:.1%}; report {args.out}/report.md"
        )
    return EXIT_OK
