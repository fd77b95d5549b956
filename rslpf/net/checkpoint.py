"""Checkpoints: data, never code. Saved atomically, loaded with ``weights_only=True`` and
checked against the configuration they claim before any weight is used.

Integrity: a file's SHA-256 is checked before torch reads it, where one is recorded: in a
digest file beside it (``<name>.sha256``, ``sha256sum`` format, written after each training
checkpoint), else in its provenance JSON (``<stem>.json``, the shipped weights' sidecar) when
that names a ``sha256``. A mismatch, an unreadable file or a file that is not a checkpoint is
one short ``ConfigError`` line; nothing here ever loads a file unsafely.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import pickle
import re
import struct
import warnings
import zipfile
from pathlib import Path
from typing import Any

import torch

from ..cache import atomic_open, atomic_path
from ..errors import ConfigError
from .config import NetConfig
from .rslnet import RSLNet

__all__ = [
    "save_checkpoint",
    "load_checkpoint",
    "load_model",
    "export_weights",
    "file_sha256",
    "digest_path",
    "provenance_path",
    "recorded_sha256",
    "verify_sha256",
    "require_training_state",
]

log = logging.getLogger(__name__)

FORMAT = "rslpf-checkpoint-1"
DIGEST_SUFFIX = ".sha256"
_HEX64 = re.compile(r"[0-9a-f]{64}")
#: What torch raises on a file that is not a (complete) torch archive; anything else is a bug.
#: What torch.load raises on a file that is not a checkpoint: a garbage byte stream reaches the
#: unpickler, which may fail in any of its steps (IndexError: /etc/passwd as weights).
_UNREADABLE = (
    pickle.UnpicklingError,
    RuntimeError,
    EOFError,
    zipfile.BadZipFile,
    ValueError,
    KeyError,
    IndexError,
    TypeError,
    AttributeError,
    struct.error,
    OSError,
)
#: The keys a training checkpoint holds beyond the inference weights.
TRAINING_KEYS = ("state", "generator_state", "optimizer", "train_config")


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def digest_path(path: str | Path) -> Path:
    """The digest file of a checkpoint: ``checkpoint.pt`` -> ``checkpoint.pt.sha256``."""
    path = Path(path)
    return path.with_name(path.name + DIGEST_SUFFIX)


def provenance_path(path: str | Path) -> Path:
    """The provenance JSON beside shipped weights: ``rslnet_cpu.pt`` -> ``rslnet_cpu.json``."""
    return Path(path).with_suffix(".json")


def _digest_file_sha(digest: Path) -> str:
    """The hex digest a ``.sha256`` file records (its first word); ConfigError when it has none."""
    words = digest.read_text(errors="replace").split()
    sha = words[0].lower() if words else ""
    if not _HEX64.fullmatch(sha):
        raise ConfigError(f"{digest}: not a SHA-256 digest file (expected 64 hex digits first)")
    return sha


def _provenance_sha(sidecar: Path) -> str | None:
    """The ``sha256`` a provenance JSON records, or None where it records none."""
    try:
        meta = json.loads(sidecar.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{sidecar}: provenance of {sidecar.stem}.pt is not valid JSON ({exc})") from exc
    sha = meta.get("sha256") if isinstance(meta, dict) else None
    if sha is None:
        return None
    if not isinstance(sha, str) or not _HEX64.fullmatch(sha.lower()):
        raise ConfigError(f"{sidecar}: sha256 {sha!r} is not 64 hex digits")
    return sha.lower()


def recorded_sha256(path: str | Path) -> tuple[str, Path] | None:
    """(digest, where it is recorded) for a checkpoint: its ``.sha256`` file, else its
    provenance JSON's ``sha256``; None where neither records one."""
    digest = digest_path(path)
    if digest.is_file():
        return _digest_file_sha(digest), digest
    sidecar = provenance_path(path)
    if sidecar.is_file() and sidecar != Path(path):
        sha = _provenance_sha(sidecar)
        if sha is not None:
            return sha, sidecar
    return None


def verify_sha256(path: str | Path) -> bool:
    """Check a checkpoint against its recorded SHA-256: True when it matches, False when none
    is recorded, ConfigError (one line, both digests shortened) when it differs."""
    recorded = recorded_sha256(path)
    if recorded is None:
        return False
    want, where = recorded
    got = file_sha256(path)
    if got != want:
        raise ConfigError(
            f"{path}: SHA-256 {got[:12]}... differs from {want[:12]}... recorded in {Path(where).name} "
            "(the file is corrupt or was replaced; restore it)"
        )
    return True


def save_checkpoint(path: str | Path, payload: dict[str, Any], write_digest: bool = False) -> None:
    """Write ``payload`` (tensors, numbers, strings, nested dicts/lists) atomically. With
    ``write_digest``, ``<name>.sha256`` follows it: the old digest is removed first and the new
    one written (atomically) only after the checkpoint is in place, so an interrupted save
    leaves a checkpoint without a digest (loaded unverified), never a false mismatch."""
    path = Path(path)
    digest = digest_path(path)
    if write_digest:
        with contextlib.suppress(FileNotFoundError):
            digest.unlink()
    with atomic_path(path) as tmp:
        torch.save({"format": FORMAT, **payload}, tmp)
        sha = file_sha256(tmp) if write_digest else ""
    if write_digest:
        with atomic_open(digest, "w") as f:
            f.write(f"{sha}  {path.name}\n")


def _unreadable_reason(exc: BaseException) -> str:
    """Torch's multi-line complaint about a bad file as a short reason (never its advice)."""
    text = str(exc)
    if isinstance(exc, pickle.UnpicklingError):
        found = re.search(r"WeightsUnpickler error:\s*(.+?)(?: was not an allowed global|\n|$)", text)
        detail = found.group(1).strip().rstrip(".") if found else "unsupported content"
        return f"not plain tensors and data, which is all rslpf loads ({detail})"
    if isinstance(exc, EOFError):
        return "empty or truncated file"
    if isinstance(exc, KeyError):
        return f"not a torch archive (no record {text})"
    if isinstance(exc, (IndexError, TypeError, AttributeError, struct.error)):
        return "not a torch archive (its bytes are no pickle of tensors)"
    first = next((line.strip() for line in text.splitlines() if line.strip()), type(exc).__name__)
    first = re.sub(r"^\[enforce fail at [^\]]*\]\s*\.?\s*", "", first)
    first = first.split(". ")[0].rstrip(".")
    if "central directory" in first or isinstance(exc, zipfile.BadZipFile):
        return f"truncated or not a torch archive ({first})"
    return first[:160]


def load_checkpoint(path: str | Path, verify: bool = True) -> dict[str, Any]:
    """Read a checkpoint safely (no pickled code); ConfigError naming the file when it is
    missing, corrupt, not an rslpf checkpoint, or (``verify``) differs from its recorded
    SHA-256 (``verify_sha256``)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such checkpoint")
    if verify and not verify_sha256(path):
        log.debug("%s: no SHA-256 recorded; loaded unverified", path)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*pickle protocol.*", category=UserWarning)
            data = torch.load(path, map_location="cpu", weights_only=True)
    except _UNREADABLE as exc:
        raise ConfigError(f"{path}: not a readable checkpoint: {_unreadable_reason(exc)}") from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ConfigError(f"{path}: not an rslpf checkpoint (no {FORMAT!r} marker)")
    if "net_config" not in data or "model" not in data:
        raise ConfigError(f"{path}: checkpoint lacks its net_config or model weights")
    return data


def require_training_state(path: str | Path, data: dict[str, Any], keys: tuple[str, ...] = TRAINING_KEYS) -> None:
    """ConfigError (one line) unless ``data`` holds a training run's state: inference weights
    (e.g. the shipped ``rslnet_cpu.pt``) cannot be resumed, only used with ``--init-from``."""
    missing = [k for k in keys if k not in data]
    if missing:
        raise ConfigError(
            f"{path}: inference weights without training state (no {', '.join(missing)}); "
            "a run resumes only from the checkpoint.pt its trainer wrote (start from weights with --init-from)"
        )


def load_model(
    path: str | Path, expect: NetConfig | None = None, device: str | torch.device = "cpu"
) -> tuple[RSLNet, dict]:
    """An RSLNet in eval mode from a checkpoint (full training state or exported weights).

    With ``expect``, a checkpoint of another configuration raises ConfigError. Weights stored
    in half precision are cast back to float32.
    """
    data = load_checkpoint(path)
    config = NetConfig.from_dict(data["net_config"])
    config.validate()
    if expect is not None and config.to_dict() != expect.to_dict():
        raise ConfigError(
            f"{path}: checkpoint is for net config {config.name!r}, which differs from the expected {expect.name!r}"
        )
    model = RSLNet(config)
    state = {k: v.float() if v.is_floating_point() else v for k, v in data["model"].items()}
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:
        reason = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())[:200]
        raise ConfigError(f"{path}: weights do not fit net config {config.name!r}: {reason}") from exc
    return model.to(device).eval(), data


def export_weights(model: RSLNet, path: str | Path, meta: dict[str, Any], half: bool = True) -> None:
    """Ship inference weights only (half precision by default) with their config and ``meta``;
    the caller records ``file_sha256(path)`` in the provenance JSON beside them."""
    state = {
        k: (v.half() if half and v.is_floating_point() else v).detach().cpu() for k, v in model.state_dict().items()
    }
    save_checkpoint(path, {"net_config": model.config.to_dict(), "model": state, "meta": meta})
