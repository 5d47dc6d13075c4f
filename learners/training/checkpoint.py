"""Training checkpoints and policy files: written atomically, checked on load.

A checkpoint (``checkpoint.pt``) is one ``torch.save`` file holding a format tag and
version, the full run config (``TrainSpec.to_dict``), every agent's model, the shared
optimizer, the counters (steps, updates, episodes, wall time, worker generation,
restarts) and the RNG state: what resuming needs. A policy file (``policy.pt``) holds
the config, the models and the counters alone, with a tag of its own: what evaluation
and ``train.init_from`` need, about a third of the checkpoint's size. A finished run
writes both; a run kept as ``policy.pt`` alone is read like any other but is not
resumed. Either is written to a temporary file in the same folder, synced and moved
into place with ``os.replace``, so a crash mid-write leaves the previous file whole.

Loading refuses, with ``CheckpointError``: a missing file, a file torch cannot read
(truncated, not a checkpoint), a foreign format or version, and a config whose env
shape (agents, view, message bits, position input) or policy architecture differs
from the one asked for. Training hyperparameters may differ (a run can be extended).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import torch

from mjnav.world.config import SPACE_KEYS
from mjnav.world.errors import UserError

FORMAT = "mjnav-a3c-checkpoint"
VERSION = 1
#: Config entries a checkpoint must agree on ("table.key"; "policy" means all of it).
COMPATIBLE_KEYS = (*(f"env.{key}" for key in SPACE_KEYS), "policy")
REQUIRED = ("config", "models", "optimizer", "counters", "rng")
POLICY_FORMAT = "mjnav-a3c-policy"
POLICY_VERSION = 1
#: What a policy file holds besides its tags: a checkpoint without optimizer and RNG.
POLICY_REQUIRED = ("config", "models", "counters")
#: Config entries added after checkpoints were written, with the value every older run
#: had in effect: a checkpoint without the entry is compared as if it held that value.
ADDED_DEFAULTS: dict[str, Any] = {
    "policy.input_norm": False,
    "env.goal_known_by": [],
    "policy.goal_known_by": [],
}


class CheckpointError(UserError, ValueError):
    """A checkpoint is missing, corrupt or from an incompatible configuration."""


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` plus the format tags to ``path`` atomically."""
    return _save_atomic(path, {"format": FORMAT, "version": VERSION, **payload})


def save_policy(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write the ``POLICY_REQUIRED`` entries of ``payload`` (a checkpoint's, say) plus
    the policy file's tags to ``path`` atomically; the rest is left out."""
    missing = [k for k in POLICY_REQUIRED if k not in payload]
    if missing:
        raise ValueError(
            f"a policy file needs {list(POLICY_REQUIRED)}; the payload lacks {missing}"
        )
    kept = {k: payload[k] for k in POLICY_REQUIRED}
    return _save_atomic(path, {"format": POLICY_FORMAT, "version": POLICY_VERSION, **kept})


def _save_atomic(path: str | Path, data: dict[str, Any]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(data, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_checkpoint(
    path: str | Path, expected_config: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Read and check a checkpoint; with ``expected_config``, check compatibility too."""
    data = _read(path)
    if data.get("format") != FORMAT:
        raise CheckpointError(f"{str(path)!r} is not an mjnav A3C checkpoint (no {FORMAT!r} tag)")
    return _checked(path, data, VERSION, REQUIRED, expected_config)


def load_weights(path: str | Path, expected_config: dict[str, Any] | None = None) -> dict[str, Any]:
    """Read and check a checkpoint or a policy file: its ``config``, ``models`` and
    ``counters`` (and, from a checkpoint, the rest); with ``expected_config``, check
    compatibility too."""
    data = _read(path)
    if data.get("format") == FORMAT:
        return _checked(path, data, VERSION, REQUIRED, expected_config)
    if data.get("format") == POLICY_FORMAT:
        return _checked(path, data, POLICY_VERSION, POLICY_REQUIRED, expected_config)
    raise CheckpointError(
        f"{str(path)!r} is not an mjnav A3C checkpoint or policy file "
        f"(no {FORMAT!r} or {POLICY_FORMAT!r} tag)"
    )


def _read(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds for truncated or foreign files
        raise CheckpointError(
            f"checkpoint {str(path)!r} is corrupt or not a torch file ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''})"
        ) from None
    if not isinstance(data, dict):
        raise CheckpointError(f"{str(path)!r} is not an mjnav A3C checkpoint (not a dict)")
    return data


def _checked(
    path: str | Path,
    data: dict[str, Any],
    version: int,
    required: tuple[str, ...],
    expected_config: dict[str, Any] | None,
) -> dict[str, Any]:
    """``data`` once its version and entries are as they must be (else a named error)."""
    what = "checkpoint" if data["format"] == FORMAT else "policy file"
    if data.get("version") != version:
        raise CheckpointError(
            f"{what} {str(path)!r} has format version {data.get('version')!r}; "
            f"this code reads version {version}"
        )
    missing = [k for k in required if k not in data]
    if missing:
        raise CheckpointError(f"{what} {str(path)!r} lacks {missing}")
    if expected_config is not None:
        check_compatible(data["config"], expected_config, where=str(path))
    return data


def check_compatible(
    saved: dict[str, Any], current: dict[str, Any], where: str = "checkpoint"
) -> None:
    """Raise ``CheckpointError`` naming every ``COMPATIBLE_KEYS`` entry that differs."""

    def get(config: dict[str, Any], dotted: str) -> Any:
        value: Any = config
        for part in dotted.split("."):
            value = value.get(part) if isinstance(value, dict) else None
        return value

    diffs = []
    for key in COMPATIBLE_KEYS:
        old, new = get(saved, key), get(current, key)
        old = ADDED_DEFAULTS.get(key) if old is None else old
        new = ADDED_DEFAULTS.get(key) if new is None else new
        if isinstance(old, dict) and isinstance(new, dict):
            for k in sorted(set(old) | set(new)):
                dotted = f"{key}.{k}"
                was = old.get(k, ADDED_DEFAULTS.get(dotted))
                now = new.get(k, ADDED_DEFAULTS.get(dotted))
                if was != now:
                    diffs.append(f"{dotted}: checkpoint {was!r}, asked {now!r}")
        elif old != new:
            diffs.append(f"{key}: checkpoint {old!r}, asked {new!r}")
    if diffs:
        raise CheckpointError(f"{where} is from an incompatible config: " + "; ".join(diffs))
