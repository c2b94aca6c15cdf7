"""Build the backend and the policy named in the config."""

from __future__ import annotations

import sys

from cell.config import CellConfig, ConfigError
from core.observation import CameraModel
from hal.interfaces import Backend
from policy.baselines import BASELINES, make_baseline
from policy.plan import Policy


def camera_model(config: CellConfig) -> CameraModel:
    return config.camera.model()


def make_backend(config: CellConfig, seed: int, rehearsal_faults: tuple[str, ...] = ()) -> Backend:
    """The backend `config` names; `rehearsal_faults` (a rehearsal only) inject what the start-up checks catch."""
    name = config.backend.name
    if name == "fake":
        return _fake_backend(config, seed)
    if name == "sim":
        from hal.sim import build_sim_backend

        return build_sim_backend(
            config.backend.sim, camera_model(config), config.bin, config.hand.geometry(), config.task.objects, seed
        )
    if name == "nextage":
        if config.backend.dry_run:
            return _dry_run_backend(config, seed)
        if config.backend.rehearse:
            return _rehearsal_backend(config, seed, rehearsal_faults)
        from cell.real_cell.devices import build_real_backend

        return build_real_backend(config)
    raise ConfigError(f"backend.name = {name!r}: no such backend (available: fake, sim, nextage)")


def _dry_run_backend(config: CellConfig, seed: int) -> Backend:
    from hal.nextage.dry_run import with_dry_run_arm
    from hal.nextage.planner import NextagePlanner

    try:
        planner = NextagePlanner(config.backend.nextage)
    except ValueError as bad:
        raise ConfigError(f"[backend.nextage]: {bad}") from None
    return with_dry_run_arm(_fake_backend(config, seed), planner, config.backend.dry_run_time_scale)


def _rehearsal_backend(config: CellConfig, seed: int, faults: tuple[str, ...]) -> Backend:
    """The real cell's backend over the rehearsal's doubles; disconnecting it ends the doubles."""
    from cell.real_cell.rehearsal import start_rehearsal

    rehearsal = start_rehearsal(config, seed, faults)
    backend = rehearsal.backend
    disconnect = backend.disconnect

    def disconnect_and_close():
        try:
            disconnect()
        finally:
            print(rehearsal.report(), file=sys.stderr)
            rehearsal.close()

    backend.disconnect = disconnect_and_close
    return backend


def _fake_backend(config: CellConfig, seed: int) -> Backend:
    from hal.fake import build_fake_backend

    return build_fake_backend(
        config.backend.fake, camera_model(config), config.bin, config.hand.geometry(), config.task.objects, seed
    )


def make_policy(config: CellConfig, seed: int) -> Policy:
    name = config.policy.name
    if name in BASELINES:
        return make_baseline(name, config.fge_params(), seed, workspace_xy_m=bin_workspace(config))
    if name == "asp":
        return make_asp_policy(config)
    raise ConfigError(f"policy.name = {name!r}: no such policy (available: {', '.join(BASELINES)}, asp)")


def make_asp_policy(config: CellConfig) -> Policy:
    """The learned policy (IM, FM; FM-R with task.recovery) from the checkpoint in policy.model_path,
    or, when that is empty, the model shipped with the project (policy/models/sim_fm.pt)."""
    from policy.asp_model import CheckpointError
    from policy.asp_policy import AspPolicy, AspScorer
    from policy.shipped_models import shipped_model_path

    p = config.policy
    path = p.model_path or shipped_model_path()
    try:
        scorer = AspScorer.from_checkpoint(path, device=p.device, expect_backbone=p.backbone)
    except (CheckpointError, RuntimeError) as bad:
        if p.model_path:
            raise ConfigError(f"policy.model_path: {bad}") from None
        raise ConfigError(
            f"policy.model_path is empty, so the shipped model is used, and it cannot be loaded: "
            f"{bad}; restore policy/models/ from the repository or give --model PATH"
        ) from None
    return AspPolicy(
        scorer, config.fge_params(), bin_workspace(config), p_thld=scorer.p_thld_for(p.p_thld), tie_break=p.tie_break
    )


def bin_workspace(config: CellConfig) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) of the bin interior: grasps outside it (the rim, the floor around) are dropped."""
    return config.bin.interior_xy(config.pick.wall_margin_m)
