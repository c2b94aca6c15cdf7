"""The bench's record of finished runs (`runs.jsonl` in its out folder), so a long bench can stop and go on.

Every run is appended as soon as it finishes, with a fingerprint of what decides its outcome: the cell
config of its row and column (less the `run` section, which only says where output goes and how it is
shown), the setting, and the contents of its ASP checkpoint (not its path, so a clone elsewhere resumes).
A later `cell bench` into the same folder takes a finished run whose fingerprint matches instead of
running it again; a crashed one is run again. A run of the same method, setting and seed with another
fingerprint is an error: the folder holds another experiment, and mixing the two would be wrong. Each
record also names the code version it ran on, which the table's notes list.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import subprocess
from functools import lru_cache
from pathlib import Path

from cell.config import ConfigError, RunConfig

RECORDS_FILE = "runs.jsonl"
REPO_ROOT = Path(__file__).resolve().parents[1]


def run_key(record: dict) -> tuple[str, str, int]:
    return record["method"], record["setting"], int(record["seed"])


@lru_cache(maxsize=None)
def _file_sha256(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def fingerprint(config, setting, uses_model: bool) -> str:
    """What decides a run's outcome besides its seed, as a short hash (see the module docstring)."""
    described = dataclasses.asdict(dataclasses.replace(config, run=RunConfig()))
    model_path = described["policy"].pop("model_path", None)
    described["model_sha256"] = _file_sha256(str(model_path)) if uses_model and model_path else None
    described["setting"] = dataclasses.asdict(setting)
    text = json.dumps(described, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@lru_cache(maxsize=1)
def code_version() -> str:
    """The git commit the bench runs on, "+changes" when its code differs from it; "unknown" outside git."""
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO_ROOT, capture_output=True,
                                text=True, timeout=10, check=True).stdout.strip()
        # code only: the bench's own records may be tracked files that it is appending to
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "*.py", "*.toml"],
                               cwd=REPO_ROOT, capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit + ("+changes" if dirty else "")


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
            raise ConfigError(f"{path} line {number} is not a bench run record ({bad}); "
                              f"move the file away to start this bench afresh") from bad
    return records


def reusable(previous: dict[tuple[str, str, int], dict], key: tuple[str, str, int], expected: str,
             out_dir: Path) -> dict | None:
    """The finished record of this run to take instead of running it, None to run it (absent or crashed)."""
    record = previous.get(key)
    if record is None:
        return None
    if record.get("fingerprint") != expected:
        method, setting, seed = key
        raise ConfigError(f"{Path(out_dir) / RECORDS_FILE} already holds {method} {setting} seed {seed} run with "
                          f"another config, setting or checkpoint; give another --out (or remove that folder) "
                          f"to bench this one")
    return None if record.get("error") else record


def append_record(out_dir: Path, record: dict) -> None:
    with (Path(out_dir) / RECORDS_FILE).open("a") as f:
        f.write(json.dumps(record, default=str) + "\n")
