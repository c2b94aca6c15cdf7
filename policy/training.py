"""Supervised training of the ASP model (BCE on the labelled action's logit, Adam), with resume.

    prepare_samples  data set records -> tensors, through THE normalisation (asp_model.observation_image)
    Fitter           epochs with early stopping on validation loss, resumable after every epoch
    train_supervised the plain recipe: all training-split samples, one fit; writes model.pt
    evaluate / score_all_actions / logical_ratios / action_score_table   the figures of Tables II and III
    write_report     report.md (tables), rounds.json, learning_curve.png (matplotlib)

Validation is always the scene-held-out split (`dataset.split_by_scene`). Attempts whose
gripper closed on nothing (outcome `empty_grasp`) are left out by default: they say nothing
about the action.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from core.actions import ACTION_NAMES, ACTIONS
from policy.asp_model import (
    AspNet,
    grasp_features,
    observation_image,
    require_torchvision,
    resolve_device,
    save_checkpoint,
)
from policy.asp_policy import DEFAULT_P_THLD, predicted_action_index, recorded_p_thld
from policy.dataset import Dataset, SampleRecord, split_by_scene
from policy.threshold import full_label_matrix, is_full_label, threshold_record

STATE_NAME = "state.pt"


@dataclass(frozen=True)
class TrainConfig:
    backbone: str = "compact"
    epochs: int = 20  # plain training, and the initial model of active learning
    fine_tune_epochs: int = 8  # per active-learning round
    batch_size: int = 64
    learning_rate: float = 1e-3
    fine_tune_learning_rate: float = 3e-4
    weight_decay: float = 1e-4
    patience: int = 4  # epochs without a better validation loss before a fit stops
    validation_fraction: float = 0.2
    device: str = "auto"
    threads: int = 0  # CPU threads for torch; 0 = torch's default (one per core). 1 on a busy machine.
    seed: int = 0
    augment_flips: bool = True  # mirror image and grasp: the bin and the outcome have no handedness
    include_empty_grasps: bool = False
    imagenet_weights: str = ""  # resnet50 only: a local torchvision state dict file
    # Module III's threshold for judging logical samples (and active learning's pool queries); None: each
    # model's own tuned threshold where the validation split has full labels (policy.threshold), else 0.5
    p_thld: float | None = None
    # active learning (Algorithm 1)
    transfer_ratio: float = 0.4
    # threshold defining the seed set's neighbourhood-optimal action a*(n); None: p_thld (see active_learning)
    seed_p_thld: float | None = None
    max_rounds: int = 8  # fine-tuning rounds after the initial model
    round_patience: int = 2  # rounds without a better validation loss before active learning stops

    def __post_init__(self):
        for name in ("epochs", "batch_size", "patience"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.fine_tune_epochs < 0 or self.max_rounds < 0 or self.round_patience < 1:
            raise ValueError("fine_tune_epochs and max_rounds must be >= 0, round_patience >= 1")
        if not 0.0 < self.transfer_ratio <= 1.0:
            raise ValueError(f"transfer_ratio must be in (0, 1], got {self.transfer_ratio}")
        if self.p_thld is not None and not 0.0 <= self.p_thld <= 1.0:
            raise ValueError(f"p_thld must be in [0, 1], got {self.p_thld}")
        if not 0.0 < self.validation_fraction < 1.0:
            raise ValueError(f"validation_fraction must be in (0, 1), got {self.validation_fraction}")
        if self.backbone == "resnet50":
            require_torchvision()  # before the data is read, not after

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


# Where training reports: a line callable. One that also has `count(done, total)` hears every batch of a fit as
# well (the command line draws its progress bar from it); policy knows nothing of how it is drawn.
Progress = Callable[[str], None]


def stderr_progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------- tensors


@dataclass
class PreparedSet:
    """Samples as tensors; `ids[i]` is the data set sample id of row i."""

    ids: list[str]
    images: torch.Tensor  # (N, 224, 224) float16, observation_image output
    grasps: torch.Tensor  # (N, 2) float32 in [0, 1]
    actions: torch.Tensor  # (N,) int64 index into ACTIONS
    labels: torch.Tensor  # (N,) float32 0/1
    objects: list[int | None] = field(default_factory=list)
    scene_ids: list[str] = field(default_factory=list)
    # a `cell datagen` sample's scene tried every action on its grasp: {action name: 0/1}; else None
    full_labels: list[dict | None] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.ids)

    def subset(self, rows) -> PreparedSet:
        rows = torch.as_tensor(list(rows), dtype=torch.long)
        picked = rows.tolist()
        return PreparedSet(
            [self.ids[i] for i in picked],
            self.images[rows],
            self.grasps[rows],
            self.actions[rows],
            self.labels[rows],
            [self.objects[i] for i in picked],
            [self.scene_ids[i] for i in picked],
            [self.full_labels[i] for i in picked],
        )

    def fully_labelled_scene_rows(self) -> list[int]:
        """One row per scene whose every action's outcome is known (all its rows share one grasp)."""
        first: dict[str, int] = {}
        for i, (scene, label) in enumerate(zip(self.scene_ids, self.full_labels)):
            if is_full_label(label):
                first.setdefault(scene, i)
        return sorted(first.values())


def usable(records: list[SampleRecord], include_empty_grasps: bool = False) -> list[SampleRecord]:
    return [r for r in records if include_empty_grasps or r.extra.get("outcome") != "empty_grasp"]


def prepare_samples(dataset: Dataset, records: list[SampleRecord], progress: Progress | None = None) -> PreparedSet:
    n = len(records)
    images = torch.empty((n, 224, 224), dtype=torch.float16)
    grasps = np.empty((n, 2), np.float32)
    started = time.monotonic()
    for i, record in enumerate(records):
        image, crop = observation_image(dataset.frame(record), record.workspace_xy_m)
        images[i] = torch.from_numpy(image)
        grasps[i] = grasp_features(crop, [(record.grasp.u_px, record.grasp.v_px)])[0]
        if progress and (i + 1) % 1000 == 0:
            progress(f"  prepared {i + 1}/{n} samples ({time.monotonic() - started:.0f} s)")
    return PreparedSet(
        [r.sample_id for r in records],
        images,
        torch.from_numpy(grasps),
        torch.tensor([r.action_index for r in records], dtype=torch.long),
        torch.tensor([float(r.success) for r in records], dtype=torch.float32),
        [r.objects for r in records],
        [r.scene_id for r in records],
        [r.extra.get("successes") for r in records],
    )


def _batches(n: int, size: int, generator: torch.Generator | None = None):
    order = torch.randperm(n, generator=generator) if generator is not None else torch.arange(n)
    for start in range(0, n, size):
        yield order[start : start + size]


def _augment(images: torch.Tensor, grasps: torch.Tensor, generator: torch.Generator):
    """Random horizontal and vertical mirror per row (grasp mirrored with it)."""
    grasps = grasps.clone()
    for dim, column in ((2, 0), (1, 1)):  # image (B, H, W): W <-> u, H <-> v
        flip = torch.rand(images.shape[0], generator=generator) < 0.5
        if flip.any():
            images = images.clone()
            images[flip] = images[flip].flip(dim)
            grasps[flip, column] = 1.0 - grasps[flip, column]
    return images, grasps


# ---------------------------------------------------------------------------- evaluation


def score_all_actions(model: AspNet, data: PreparedSet, device, batch_size: int = 128) -> np.ndarray:
    """(N, 7) success probabilities of every action at each sample's observation and grasp."""
    model.eval()
    out = np.empty((len(data), len(ACTIONS)), np.float32)
    with torch.inference_mode():
        for rows in _batches(len(data), batch_size):
            features = model.encode(data.images[rows].to(device, torch.float32))
            grasps = data.grasps[rows].to(device)
            for a in range(len(ACTIONS)):
                index = torch.full((len(rows),), a, dtype=torch.long, device=device)
                out[rows.numpy(), a] = torch.sigmoid(model.logits_from_features(features, grasps, index)).cpu().numpy()
    return out


def evaluate(model: AspNet, data: PreparedSet, device, batch_size: int = 128) -> dict:
    """BCE loss and accuracy (p >= 0.5 vs label) of the labelled action."""
    if len(data) == 0:
        return {"loss": float("nan"), "accuracy": float("nan"), "n": 0}
    model.eval()
    loss_sum, correct = 0.0, 0
    bce = nn.BCEWithLogitsLoss(reduction="sum")
    with torch.inference_mode():
        for rows in _batches(len(data), batch_size):
            logits = model(
                data.images[rows].to(device, torch.float32), data.grasps[rows].to(device), data.actions[rows].to(device)
            )
            labels = data.labels[rows].to(device)
            loss_sum += float(bce(logits, labels))
            correct += int(((logits >= 0) == (labels >= 0.5)).sum())
    return {"loss": loss_sum / len(data), "accuracy": correct / len(data), "n": len(data)}


def predicted_actions(scores: np.ndarray, p_thld: float) -> np.ndarray:
    """A(pred) per sample: Module III on that sample's grasp alone."""
    return np.array([predicted_action_index(row, p_thld) for row in scores], dtype=int)


def logical_ratios(scores: np.ndarray, data: PreparedSet, p_thld: float) -> dict:
    """Share of S=1 samples that are success-logical, of S=0 samples that are failure-logical."""
    predicted = predicted_actions(scores, p_thld)
    label = data.actions.numpy()
    success = data.labels.numpy() >= 0.5
    s_logical = success & (predicted <= label)
    f_logical = ~success & (predicted > label)
    return {
        "success_logical": float(s_logical.sum() / max(success.sum(), 1)),
        "failure_logical": float(f_logical.sum() / max((~success).sum(), 1)),
        "n_success": int(success.sum()),
        "n_failure": int((~success).sum()),
    }


def action_score_table(scores: np.ndarray, data: PreparedSet) -> dict:
    """Table III: mean predicted score of the labelled action, per action, for S=1 and S=0 samples."""
    label = data.actions.numpy()
    success = data.labels.numpy() >= 0.5
    table = {}
    for s_name, mask in (("S=1", success), ("S=0", ~success)):
        row = {}
        for a, name in enumerate(ACTION_NAMES):
            rows = mask & (label == a)
            row[name] = {"mean": float(scores[rows, a].mean()) if rows.any() else None, "n": int(rows.sum())}
        table[s_name] = row
    return table


# ---------------------------------------------------------------------------- fitting


@dataclass
class FitState:
    """Where a fit stands after a finished epoch: enough to resume it."""

    label: str
    epochs: int
    learning_rate: float
    epoch_done: int = 0
    best_loss: float = math.inf
    best_weights: dict | None = None
    bad_epochs: int = 0
    optimizer: dict | None = None
    finished: bool = False

    def as_state(self) -> dict:
        return dataclasses.asdict(self)

    @staticmethod
    def from_state(d: dict) -> FitState:
        return FitState(**d)

    def extended_to(self, epochs: int, patience: int) -> FitState:
        """The same fit with a (new) epoch budget, as `--resume` with another --epochs asks; an early stop stays."""
        self.epochs = epochs
        self.finished = self.bad_epochs >= patience or self.epoch_done >= epochs
        return self


class Fitter:
    """Trains `model` on a training set, early-stopping on the validation loss; keeps the best weights."""

    def __init__(
        self,
        model: AspNet,
        config: TrainConfig,
        device,
        history: list[dict],
        progress: Progress,
        persist: Callable[[FitState], None] | None = None,
    ):
        self.model = model
        self.config = config
        self.device = device
        self.history = history  # one dict per epoch, appended (the learning curve)
        self.progress = progress
        self.count = getattr(progress, "count", None) or (lambda done, total: None)
        self.persist = persist or (lambda state: None)

    def fit(self, train: PreparedSet, validation: PreparedSet, state: FitState, round_index: int) -> FitState:
        c = self.config
        optimizer = torch.optim.Adam(self.model.parameters(), lr=state.learning_rate, weight_decay=c.weight_decay)
        if state.optimizer is not None:
            optimizer.load_state_dict(state.optimizer)
        bce = nn.BCEWithLogitsLoss()
        per_epoch = math.ceil(len(train) / c.batch_size)
        while not state.finished and state.epoch_done < state.epochs:
            epoch = state.epoch_done + 1
            generator = torch.Generator().manual_seed(c.seed * 1_000_003 + round_index * 1009 + epoch)
            self.model.train()
            started, loss_sum, seen = time.monotonic(), 0.0, 0
            for batch, rows in enumerate(_batches(len(train), c.batch_size, generator), 1):
                if len(rows) < 2:
                    continue  # batch norm needs two rows
                images, grasps = train.images[rows].to(torch.float32), train.grasps[rows]
                if c.augment_flips:
                    images, grasps = _augment(images, grasps, generator)
                logits = self.model(images.to(self.device), grasps.to(self.device), train.actions[rows].to(self.device))
                loss = bce(logits, train.labels[rows].to(self.device))
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                loss_sum += loss.detach().item() * len(rows)
                seen += len(rows)
                self.count(state.epoch_done * per_epoch + batch, state.epochs * per_epoch)
            val = evaluate(self.model, validation, self.device)
            train_loss = loss_sum / max(seen, 1)
            self.history.append(
                {
                    "label": state.label,
                    "round": round_index,
                    "epoch": epoch,
                    "train_loss": train_loss,
                    "val_loss": val["loss"],
                    "val_accuracy": val["accuracy"],
                    "n_train": len(train),
                    "seconds": time.monotonic() - started,
                }
            )
            improved = val["loss"] < state.best_loss - 1e-4
            if improved:
                state.best_loss = val["loss"]
                state.best_weights = {k: v.detach().cpu().clone() for k, v in self.model.state_dict().items()}
                state.bad_epochs = 0
            else:
                state.bad_epochs += 1
            state.epoch_done = epoch
            self.count(epoch * per_epoch, state.epochs * per_epoch)  # a last batch too small to train on counts too
            state.optimizer = optimizer.state_dict()
            self.progress(
                f"[{state.label}] epoch {epoch}/{state.epochs}: train loss {train_loss:.4f}, val loss "
                f"{val['loss']:.4f}, val acc {val['accuracy']:.1%}{' *' if improved else ''} "
                f"({time.monotonic() - started:.0f} s, {len(train)} samples)"
            )
            if state.bad_epochs >= c.patience:
                self.progress(f"[{state.label}] early stop: no better validation loss for {c.patience} epochs")
                state.finished = True
            self.persist(state)
        state.finished = True
        if state.best_weights is not None:
            self.model.load_state_dict(state.best_weights)
        return state


# ---------------------------------------------------------------------------- plain supervised training


def load_splits(data_dir: str | Path | list[str | Path], config: TrainConfig, progress: Progress):
    """(data set, training split, validation split) of one data set folder or the union of several."""
    dataset = Dataset.merged(list(data_dir) if isinstance(data_dir, (list, tuple)) else [data_dir])
    records = usable(dataset.records, config.include_empty_grasps)
    if len(records) < 4:
        raise ValueError(f"{dataset.name}: {len(records)} usable samples; need at least 4 to train")
    train_records, val_records = split_by_scene(records, config.validation_fraction)
    if not val_records:
        raise ValueError(f"{dataset.name}: all samples come from one scene; need two or more for a validation split")
    progress(
        f"data set {dataset.name}: {len(records)} usable samples ({len(dataset) - len(records)} left out), "
        f"{len(train_records)} training / {len(val_records)} validation, by scene "
        f"({len(dataset.scenes())} scenes)"
    )
    started = time.monotonic()
    train = prepare_samples(dataset, train_records, progress)
    validation = prepare_samples(dataset, val_records, progress)
    progress(f"normalised {len(records)} observations in {time.monotonic() - started:.0f} s")
    return dataset, train, validation


def new_model(config: TrainConfig, device) -> AspNet:
    if config.threads > 0:
        torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    return AspNet(config.backbone, imagenet_weights=config.imagenet_weights or None).to(device)


def save_state(out_dir: Path, state: dict) -> None:
    tmp = out_dir / (STATE_NAME + ".tmp")
    torch.save(state, tmp)
    tmp.replace(out_dir / STATE_NAME)


def load_state(out_dir: Path, kind: str, config: TrainConfig) -> dict:
    path = out_dir / STATE_NAME
    if not path.is_file():
        raise FileNotFoundError(f"--resume: no {STATE_NAME} in {out_dir} to resume from")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as bad:
        raise ValueError(f"--resume: {path} cannot be read: {type(bad).__name__}: {str(bad)[:200]}") from None
    if state.get("kind") != kind:
        raise ValueError(f"--resume: {path} is a {state.get('kind')!r} training, not {kind!r}")
    if state.get("config", {}).get("backbone") != config.backbone:
        raise ValueError(f"--resume: {path} trains a {state['config'].get('backbone')} model, not {config.backbone}")
    return state


def train_supervised(
    data_dir: str | Path | list[str | Path],
    out_dir: str | Path,
    config: TrainConfig = TrainConfig(),
    resume: bool = False,
    progress: Progress = stderr_progress,
) -> dict:
    """Plain recipe: fit on the whole training split; writes model.pt, report.md, learning_curve.png."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    device = resolve_device(config.device)
    _, train, validation = load_splits(data_dir, config, progress)
    model = new_model(config, device)
    history: list[dict] = []
    fit_state = FitState("supervised", config.epochs, config.learning_rate)
    if resume:
        state = load_state(out_dir, "supervised", config)
        model.load_state_dict(state["model"])
        history = state["history"]
        fit_state = FitState.from_state(state["fit"]).extended_to(config.epochs, config.patience)
        progress(f"resuming supervised training after epoch {fit_state.epoch_done}")

    def persist(fs: FitState) -> None:
        save_state(
            out_dir,
            {
                "kind": "supervised",
                "config": config.as_dict(),
                "model": model.state_dict(),
                "fit": fs.as_state(),
                "history": history,
            },
        )

    Fitter(model, config, device, history, progress, persist).fit(train, validation, fit_state, 0)
    row = round_metrics(model, "supervised", 0, train, validation, None, device, config.p_thld)
    save_checkpoint(out_dir / "model.pt", model, metrics=row, train_config=config.as_dict())
    write_report(out_dir, [row], history, config, title="ASP, plain supervised training")
    progress(
        f"wrote {out_dir / 'model.pt'}: val acc {row['val_accuracy']:.1%}, val loss {row['val_loss']:.4f}"
        + threshold_summary(row)
    )
    return row


def threshold_summary(row: dict) -> str:
    t = row.get("threshold")
    if not t:
        return ""
    return (
        f"; p_thld {t['p_thld']:g} on {t['scenes']} labelled scenes: success {t['chosen']['success_rate']:.1%}, "
        f"mean A {t['chosen']['mean_complexity']:.2f}"
    )


def round_metrics(
    model: AspNet,
    name: str,
    round_index: int,
    train: PreparedSet,
    validation: PreparedSet,
    pool: PreparedSet | None,
    device,
    p_thld: float | None,
) -> dict:
    """One column of Table II (and Table III) for a model; logical ratios at `p_thld` (None: its tuned one)."""
    val_eval = evaluate(model, validation, device)
    val_scores = score_all_actions(model, validation, device)
    threshold = tuned_threshold(val_scores, validation)
    row = {
        "model": name,
        "round": round_index,
        "n_train": len(train),
        "n_pool": len(pool) if pool is not None else 0,
        "val_loss": val_eval["loss"],
        "val_accuracy": val_eval["accuracy"],
        "n_validation": len(validation),
        "threshold": threshold,
        "action_scores": action_score_table(val_scores, validation),
    }
    row["p_thld"] = judging_p_thld(p_thld, row)
    row["validation_logical"] = logical_ratios(val_scores, validation, row["p_thld"])
    if pool is not None and len(pool):
        row["pool_logical"] = logical_ratios(score_all_actions(model, pool, device), pool, row["p_thld"])
    return row


def judging_p_thld(p_thld: float | None, row: dict) -> float:
    """The threshold a model's Module III is judged at: the one given, else the model's tuned one, else 0.5."""
    if p_thld is not None:
        return p_thld
    tuned = recorded_p_thld(row)
    return DEFAULT_P_THLD if tuned is None else tuned


def tuned_threshold(val_scores: np.ndarray, validation: PreparedSet) -> dict | None:
    """Module III's threshold for this model, chosen on the fully labelled validation scenes (policy.threshold);
    None when the validation split has none (real-robot data: one action per grasp)."""
    rows = validation.fully_labelled_scene_rows()
    if not rows:
        return None
    return threshold_record(val_scores[rows], full_label_matrix([validation.full_labels[i] for i in rows]))


# ---------------------------------------------------------------------------- report


def _pct(x) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f}"


def markdown_tables(rows: list[dict]) -> str:
    names = [r["model"] for r in rows]
    lines = ["| | " + " | ".join(names) + " |", "|---|" + "---|" * len(rows)]
    lines.append("| # samples in training data | " + " | ".join(str(r["n_train"]) for r in rows) + " |")
    lines.append("| # samples in data pool | " + " | ".join(str(r["n_pool"]) for r in rows) + " |")
    lines.append(
        "| ratio of success-logical, validation (%) | "
        + " | ".join(_pct(r["validation_logical"]["success_logical"]) for r in rows)
        + " |"
    )
    lines.append(
        "| ratio of failure-logical, validation (%) | "
        + " | ".join(_pct(r["validation_logical"]["failure_logical"]) for r in rows)
        + " |"
    )
    if any("pool_logical" in r for r in rows):
        lines.append(
            "| ratio of success-logical, pool (%) | "
            + " | ".join(_pct(r.get("pool_logical", {}).get("success_logical")) for r in rows)
            + " |"
        )
        lines.append(
            "| ratio of failure-logical, pool (%) | "
            + " | ".join(_pct(r.get("pool_logical", {}).get("failure_logical")) for r in rows)
            + " |"
        )
    lines.append("| validation accuracy (%) | " + " | ".join(_pct(r["val_accuracy"]) for r in rows) + " |")
    lines.append("| validation loss | " + " | ".join(f"{r['val_loss']:.4f}" for r in rows) + " |")
    out = "\n".join(lines) + threshold_lines(rows)
    for r in rows:
        table = r["action_scores"]
        out += (
            f"\n\nAverage predicted score of the labelled action, validation samples, {r['model']}:\n\n"
            "| | " + " | ".join(ACTION_NAMES) + " |\n|---|" + "---|" * len(ACTION_NAMES) + "\n"
        )
        for s_name in ("S=1", "S=0"):
            cells = [
                ("-" if c["mean"] is None else f"{c['mean']:.3f}") + f" ({c['n']})" for c in table[s_name].values()
            ]
            out += f"| {s_name} | " + " | ".join(cells) + " |\n"
    return out


def threshold_lines(rows: list[dict]) -> str:
    """Each model's chosen p_thld and what Module III did with it on the fully labelled validation scenes."""
    tuned = [r for r in rows if r.get("threshold")]
    if not tuned:
        return ""
    first = tuned[0]["threshold"]
    out = (
        f"\n\nModule III on the {first['scenes']} fully labelled validation scenes (p_thld chosen by "
        f"policy.threshold: the lowest mean A within {100 * first['tolerance']:g} points of the best success):\n\n"
        "| | p_thld | success (%) | mean A |\n|---|---|---|---|\n"
    )
    for ref in first["references"]:
        out += f"| {ref['name']} | - | {_pct(ref['success_rate'])} | {ref['mean_complexity']:.2f} |\n"
    for r in tuned:
        t = r["threshold"]
        chosen = t["chosen"]
        out += (
            f"| {r['model']} | {t['p_thld']:g} | {_pct(chosen['success_rate'])} | {chosen['mean_complexity']:.2f} |\n"
        )
    return out.rstrip("\n")


def write_report(out_dir: Path, rows: list[dict], history: list[dict], config: TrainConfig, title: str) -> None:
    (out_dir / "rounds.json").write_text(
        json.dumps({"rounds": rows, "history": history, "config": config.as_dict()}, indent=1, default=float) + "\n"
    )
    judged = config.p_thld if config.p_thld is not None else "each model's tuned one"
    (out_dir / "report.md").write_text(
        f"# {title}\n\nbackbone {config.backbone}, p_thld {judged}, "
        f"transfer ratio {config.transfer_ratio}\n\n" + markdown_tables(rows) + "\n"
    )
    draw_learning_curve(out_dir / "learning_curve.png", history)


def draw_learning_curve(path: Path, history: list[dict], size=(900, 420)) -> None:
    """Validation accuracy (top) and loss (bottom) per epoch; the initial model gray, later rounds green."""
    from matplotlib.figure import Figure  # no pyplot: no global figure state, no GUI backend

    dpi = 100
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    if not history:
        fig.savefig(path, dpi=dpi)  # a blank chart: nothing trained yet
        return
    accuracy, loss = fig.subplots(2, 1, sharex=True)
    n = len(history)
    for ax, series, title in (
        (accuracy, (("val_accuracy", False),), "validation accuracy"),
        (loss, (("val_loss", False), ("train_loss", True)), "BCE loss: validation (dark), training (light)"),
    ):
        for key, light in series:
            for i in range(1, n):  # one segment per epoch, coloured by the round it belongs to
                a, b = history[i - 1][key], history[i][key]
                if not (np.isfinite(a) and np.isfinite(b)):
                    continue
                initial = history[i]["round"] == 0
                colour = ("#cacaca" if light else "#969696") if initial else ("#9dd49d" if light else "#3caa3c")
                ax.plot([i - 1, i], [a, b], color=colour, linewidth=2)
        for i in range(1, n):  # round boundaries
            if history[i]["round"] != history[i - 1]["round"]:
                ax.axvline(i, color="#b4b4dc", linewidth=1)
        ax.set_title(title, fontsize=9, loc="left")
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
    loss.set_xlabel("epochs; gray: initial model (IM), green: fine-tuning rounds; thin lines: round starts", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
