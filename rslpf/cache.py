"""The on-disk cache: where it lives, how entries are keyed, and writes that are atomic.

The cache lives in ``$RSLPF_CACHE``, else ``$XDG_CACHE_HOME/rslpf``, else ``~/.cache/rslpf``.
Every write goes to a temporary file in the destination's folder and is renamed over the
destination with ``os.replace`` only once complete, so an error or an interrupt never leaves
a half-written file under the final name (at worst a stray ``.*.tmp`` file, ignored).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import logging
import os
import tempfile
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import cv2
import numpy as np

from .errors import DataFormatError

__all__ = [
    "cache_root",
    "digest",
    "atomic_path",
    "atomic_open",
    "json_text",
    "write_json",
    "portable_path",
    "portable",
    "write_report",
    "read_json",
    "write_npz",
    "read_npz",
    "write_png",
    "read_png",
]

log = logging.getLogger(__name__)


def cache_root() -> Path:
    """The cache folder: $RSLPF_CACHE, else $XDG_CACHE_HOME/rslpf, else ~/.cache/rslpf."""
    explicit = os.environ.get("RSLPF_CACHE")
    if explicit:
        return Path(explicit).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "rslpf"


def digest(obj: Any, length: int = 12) -> str:
    """A short stable hex digest of a JSON-serialisable object (keys sorted)."""
    text = json.dumps(obj, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:length]


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (same suffix, so writers that choose a format
    by extension work); on success it replaces ``path``, on any error it is deleted."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "wb") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path`` for writing; it replaces ``path`` (flushed and
    fsynced) only when the block finishes without an error."""
    if "w" not in mode:
        raise ValueError(f"atomic_open writes; mode {mode!r} has no 'w'")
    with atomic_path(path) as tmp:
        with open(tmp, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())


def json_text(obj: Any) -> str:
    """``obj`` as the indented JSON text the cache writes (numpy scalars and arrays become
    numbers and lists, other unknown objects their str)."""

    def plain(o: Any) -> Any:
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        return str(o)

    return json.dumps(obj, indent=1, sort_keys=True, default=plain)


def write_json(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON (see ``json_text``), atomically."""
    text = json_text(obj)
    with atomic_open(path, "w") as f:
        f.write(text)


def _repository_root() -> Path:
    """The source checkout rslpf runs from (holding pyproject.toml), else the working folder."""
    root = Path(__file__).resolve().parent.parent
    return root if (root / "pyproject.toml").is_file() else Path.cwd()


def portable_path(path: str | Path) -> str:
    """``path`` as generated files write it: relative to the repository (``..`` where it lies
    outside), so that no file carries the absolute paths of the machine that wrote it."""
    p = Path(path).expanduser()
    if not p.is_absolute():
        return str(path)
    return os.path.relpath(p, _repository_root())


def portable(obj: Any) -> Any:
    """``obj`` with every string that is an absolute path made portable (``portable_path``),
    through dicts, lists and tuples."""
    if isinstance(obj, str):
        return portable_path(obj) if obj.startswith(os.sep) and not any(c.isspace() for c in obj) else obj
    if isinstance(obj, Path):
        return portable_path(obj)
    if isinstance(obj, dict):
        return {k: portable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [portable(v) for v in obj]
    return obj


def write_report(path: str | Path, obj: Any) -> None:
    """Write a command's output record (config, metrics, results) as indented JSON in its own
    key order, numpy values as numbers, paths portable, atomically."""

    def plain(o: Any) -> Any:
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        return str(o)

    text = json.dumps(portable(obj), indent=2, default=plain) + "\n"
    with atomic_open(path, "w") as f:
        f.write(text)


def read_json(path: str | Path) -> Any:
    """Read a JSON file; DataFormatError naming the file when it is not valid JSON."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DataFormatError(f"{path}: not valid JSON ({exc})") from exc


def write_npz(path: str | Path, **arrays: np.ndarray) -> None:
    """Write arrays to an .npz file (compressed), atomically."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    with atomic_open(path) as f:
        f.write(buf.getbuffer())


def read_npz(path: str | Path) -> dict[str, np.ndarray]:
    """All arrays of an .npz file; DataFormatError naming the file when it is unreadable."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise DataFormatError(f"{path}: unreadable .npz ({exc})") from exc


def write_png(path: str | Path, image: np.ndarray) -> None:
    """Write a uint8 image (H, W) or (H, W, 3) RGB (stored as PNG's RGB), atomically."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise DataFormatError(f"{path}: PNG cache images must be uint8, got {img.dtype}")
    if img.ndim == 3 and img.shape[2] == 3:
        img = img[..., ::-1]  # OpenCV writes BGR
    ok, data = cv2.imencode(".png", np.ascontiguousarray(img))
    if not ok:
        raise DataFormatError(f"{path}: could not encode PNG of shape {image.shape}")
    with atomic_open(path) as f:
        f.write(data.tobytes())


def read_png(path: str | Path) -> np.ndarray:
    """A PNG written by ``write_png`` as uint8 (H, W) or (H, W, 3) RGB."""
    path = Path(path)
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DataFormatError(f"{path}: not a readable PNG (corrupt or truncated)")
    if img.ndim == 3 and img.shape[2] == 3:
        img = img[..., ::-1]
    return np.ascontiguousarray(img)
