"""Atomic JSON checkpoints of optimiser state.

A checkpoint file is one JSON object::

    {"format": "pfsm.synth.checkpoint", "version": 1,
     "fingerprint": sha256 of the canonical JSON of "config",
     "checksum":    sha256 of the canonical JSON of {"config": ..., "state": ...},
     "config": {...},   # what defines the run: problem, settings, seed
     "state":  {...}}   # where the run is

It is written to a temporary file in the same directory and moved into place with
:func:`os.replace`, so a crash while writing leaves the previous checkpoint intact. Reading
checks the format, the checksum (a truncated or edited file is *corrupted*) and, when the
caller says what run it expects, the fingerprint (a checkpoint of *another run*); both raise
:class:`pfsm.errors.InvalidCheckpoint` saying which.

Floats survive the round trip exactly (JSON keeps ``repr`` precision); NaN and infinities are
refused, since strict JSON has none.
"""

from __future__ import annotations

__all__ = [
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_VERSION",
    "canonical_json",
    "config_fingerprint",
    "write_checkpoint",
    "read_checkpoint",
]

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path

from pfsm.errors import InvalidCheckpoint
from synth.files import atomic_write_text

CHECKPOINT_FORMAT = "pfsm.synth.checkpoint"
CHECKPOINT_VERSION = 1


def canonical_json(obj) -> str:
    """Deterministic JSON text of ``obj`` (sorted keys, no spaces, no NaN)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def config_fingerprint(config: Mapping) -> str:
    """Hex sha256 of the canonical JSON of a run's configuration."""
    return hashlib.sha256(canonical_json(config).encode()).hexdigest()


def _checksum(config: Mapping, state: Mapping) -> str:
    return hashlib.sha256(canonical_json({"config": config, "state": state}).encode()).hexdigest()


def write_checkpoint(path: str | os.PathLike, config: Mapping, state: Mapping) -> Path:
    """Write a checkpoint atomically.

    Parameters
    ----------
    path : path-like
        Destination; its directory must exist.
    config : mapping
        JSON-able description of the run (the fingerprint is computed from it).
    state : mapping
        JSON-able state of the run.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path = Path(path)
    doc = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "fingerprint": config_fingerprint(config),
        "checksum": _checksum(config, state),
        "config": config,
        "state": state,
    }
    return atomic_write_text(path, canonical_json(doc))


def _differences(expected: Mapping, found: Mapping, prefix: str = "") -> list[str]:
    out = []
    for key in sorted(set(expected) | set(found)):
        name = f"{prefix}{key}"
        if key not in found:
            out.append(f"{name} (missing in the checkpoint)")
        elif key not in expected:
            out.append(f"{name} (only in the checkpoint)")
        elif isinstance(expected[key], Mapping) and isinstance(found[key], Mapping):
            out.extend(_differences(expected[key], found[key], f"{name}."))
        elif canonical_json(expected[key]) != canonical_json(found[key]):
            out.append(f"{name} ({canonical_json(found[key])[:60]} in the checkpoint, "
                       f"{canonical_json(expected[key])[:60]} expected)")
    return out


def read_checkpoint(
    path: str | os.PathLike, expected_config: Mapping | None = None
) -> tuple[dict, dict]:
    """Read and check a checkpoint.

    Parameters
    ----------
    path : path-like
    expected_config : mapping, optional
        Configuration of the run that wants to resume; the checkpoint must have been written
        with an identical one.

    Returns
    -------
    config, state : dict

    Raises
    ------
    InvalidCheckpoint
        If the file is missing, not JSON, not a checkpoint, of another version, fails its
        checksum, or belongs to another configuration (naming the differing entries).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InvalidCheckpoint(f"checkpoint {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidCheckpoint(f"checkpoint {path} cannot be read: {exc}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidCheckpoint(
            f"checkpoint {path} is corrupted: not valid JSON ({exc.msg} at line {exc.lineno}, "
            f"column {exc.colno})"
        ) from None
    if not isinstance(doc, dict) or doc.get("format") != CHECKPOINT_FORMAT:
        raise InvalidCheckpoint(
            f"{path} is not a synthesis checkpoint (format "
            f"{doc.get('format') if isinstance(doc, dict) else type(doc).__name__!r}; "
            f"expected {CHECKPOINT_FORMAT!r})"
        )
    if doc.get("version") != CHECKPOINT_VERSION:
        raise InvalidCheckpoint(
            f"checkpoint {path} has version {doc.get('version')!r}; "
            f"this toolkit reads version {CHECKPOINT_VERSION}"
        )
    missing = [k for k in ("fingerprint", "checksum", "config", "state") if k not in doc]
    if missing:
        raise InvalidCheckpoint(f"checkpoint {path} is corrupted: missing {', '.join(missing)}")
    config, state = doc["config"], doc["state"]
    if not isinstance(config, dict) or not isinstance(state, dict):
        raise InvalidCheckpoint(f"checkpoint {path} is corrupted: config/state not objects")
    if _checksum(config, state) != doc["checksum"]:
        raise InvalidCheckpoint(
            f"checkpoint {path} is corrupted: its content does not match its checksum"
        )
    if config_fingerprint(config) != doc["fingerprint"]:
        raise InvalidCheckpoint(
            f"checkpoint {path} is corrupted: its config does not match its fingerprint"
        )
    if expected_config is not None and config_fingerprint(expected_config) != doc["fingerprint"]:
        diff = _differences(dict(expected_config), config)
        raise InvalidCheckpoint(
            f"checkpoint {path} belongs to another run: fingerprint "
            f"{doc['fingerprint'][:12]} != {config_fingerprint(expected_config)[:12]}; "
            f"differs in {'; '.join(diff[:5]) or 'nothing visible'}"
        )
    return config, state
