"""The bench's record of finished runs (`runs.jsonl` in its out folder), so a long bench can stop and go on.

Every run is appended as soon as it finishes, with the conditions that decide its outcome besides its
seed: the cell config of its row and column (less the `run` section, which only says where output goes and
how it is shown) as flat `section.field` values, the setting, and the contents of its ASP checkpoint (not
its path, so a clone elsewhere resumes). A later `cell bench` into the same folder takes a finished run
whose conditions match instead of running it again; a crashed one is run again. A config field added since
matches while it has its default (that is what the older code did), unless `VALUE_BEFORE_IT_EXISTED` says
the older code did something else; one removed since is ignored. A run
of the same method, setting and seed under other conditions is an error naming them: the folder holds
another experiment, and mixing the two would be wrong. Each record also names the code version it ran on,
which the table's notes list: a change of code that keeps the config is not caught, only shown.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import subprocess
from functools import cache, lru_cache
from pathlib import Path

from cell.config import ConfigError, RunConfig

RECORDS_FILE = "runs.jsonl"
REPO_ROOT = Path(__file__).resolve().parents[2]  # the pathspecs below are relative to it


# config fields whose default is not what the code did before they existed, with the value that was: a record
# from then must not match the new default
VALUE_BEFORE_IT_EXISTED = {
    "backend.sim.rest_time_max_s": 0.0,  # fresh bins were captured right after settling
    "backend.sim.rest_before_capture": False,  # a pile a pick disturbed was captured as it was
    "backend.sim.extra_weld_torquescale": 1.0,  # every caught segment was welded in full
    "backend.sim.weld_joined_segments": True,  # a caught segment beside the held one across a joint was welded too
    "policy.tie_break": "fge",  # Module III took the best FGE grasp among those that qualified
}


def run_key(record: dict) -> tuple[str, str, int]:
    return record["method"], record["setting"], int(record["seed"])


@cache
def _file_sha256(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def conditions(config, setting, uses_model: bool) -> dict:
    """What decides a run's outcome besides its seed, as flat JSON values (see the module docstring)."""
    described = dataclasses.asdict(dataclasses.replace(config, run=RunConfig()))
    model_path = described["policy"].pop("model_path", None)
    described["model_sha256"] = _file_sha256(str(model_path)) if uses_model and model_path else None
    described["setting"] = dataclasses.asdict(setting)
    return _flat_json(described)


def _flat_json(tree: dict) -> dict:
    """`tree` as JSON would give it back (tuples as lists, paths as strings), flattened to dotted keys."""
    return _flat(json.loads(json.dumps(tree, default=str)))


def _flat(tree: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


@lru_cache(maxsize=1)
def _default_conditions() -> dict:
    from cell.config import CellConfig

    return _flat_json(dataclasses.asdict(CellConfig()))


def differences(before: dict, now: dict) -> list[str]:
    """The conditions in which `now` differs from a recorded run's (`before`), as "key: was -> now"."""
    defaults = {**_default_conditions(), **VALUE_BEFORE_IT_EXISTED}
    out = []
    for key, value in now.items():
        was = before[key] if key in before else defaults.get(key, value)  # a field added since: as it was then
        if was != value:
            out.append(f"{key}: {was!r} -> {value!r}")
    return out


@lru_cache(maxsize=1)
def code_version() -> str:
    """The git commit the bench runs on, "+changes" when its code differs from it; "unknown" outside git."""

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=REPO_ROOT, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()

    try:
        commit = git("rev-parse", "--short", "HEAD")
        # code only: the bench's own records may be tracked files that it is appending to
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", "*.py", "*.toml")
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit + ("+changes" if dirty else "")


def platform_description() -> str:
    """What besides code and config decides a sim run's physics: the same seed on another MuJoCo release or
    CPU gives other piles (floating point differs, and a pile of harnesses is chaotic). The torch release
    can move a learned policy's near-tied scores, and so its choices."""
    import platform

    import mujoco
    import numpy
    import torch

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    return f"mujoco {mujoco.__version__}, numpy {numpy.__version__}, torch {torch.__version__}, {cpu}"


def read_records(out_dir: Path) -> dict[tuple[str, str, int], dict]:
    """The last record of every run in the folder's record file ({} when there is none)."""
    path = Path(out_dir) / RECORDS_FILE
    if not path.is_file():
        return {}
    records = {}
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
            records[run_key(record)] = record
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as bad:
            raise ConfigError(
                f"{path} line {number} is not a bench run record ({bad}); move the file away to start this bench afresh"
            ) from bad
    return records


def reusable(
    previous: dict[tuple[str, str, int], dict], key: tuple[str, str, int], expected: dict, out_dir: Path
) -> dict | None:
    """The finished record of this run to take instead of running it, None to run it (absent or crashed)."""
    record = previous.get(key)
    if record is None:
        return None
    changed = differences(record.get("conditions", {}), expected)
    if changed:
        method, setting, seed = key
        shown = "; ".join(changed[:4]) + (f"; and {len(changed) - 4} more" if len(changed) > 4 else "")
        raise ConfigError(
            f"{Path(out_dir) / RECORDS_FILE} already holds a {method} {setting} seed {seed} run "
            f"under other conditions ({shown}); give another --out (or remove that folder) to "
            f"bench these"
        )
    return None if record.get("error") else record


def append_record(out_dir: Path, record: dict) -> None:
    with (Path(out_dir) / RECORDS_FILE).open("a") as f:
        f.write(json.dumps(record, default=str) + "\n")


def finished_run(
    previous: dict, key: tuple[str, str, int], expected: dict, out_dir: Path, asked: bool
) -> tuple[dict | None, bool]:
    """(the folder's finished run to take or None, whether it was left out as a run of another experiment):
    such a run is an error where it was asked for, and only left out of the table where it was not."""
    try:
        return reusable(previous, key, expected, out_dir), False
    except ConfigError:
        if asked:
            raise
        return None, True
