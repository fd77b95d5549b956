"""Reading validated columns from a headed CSV file (the datasets' pose and GPS tables).

Every error names the file, the 1-based line (the header is line 1) and the column.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import DataFormatError

__all__ = ["read_csv"]


def read_csv(
    path: str | Path,
    columns: tuple[str, ...] = (),
    int_columns: tuple[str, ...] = (),
    text_columns: tuple[str, ...] = (),
    time_column: str | None = None,
) -> dict[str, np.ndarray]:
    """Read named columns of a CSV with a header line: floats (must be finite), int64s
    and strings. ``time_column`` (an int column) must increase strictly. Errors name the
    file, the line (1-based, the header is line 1) and the column."""
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(f"{path}: no such file")
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError as exc:
        raise DataFormatError(f"{path}: not a text CSV ({exc})") from exc
    if not lines or not lines[0].strip():
        raise DataFormatError(f"{path}: empty file (no header line)")
    header = [h.strip() for h in lines[0].split(",")]
    for name in (*columns, *int_columns, *text_columns):
        if name not in header:
            raise DataFormatError(f"{path}: line 1: missing column {name!r} (header: {','.join(header)})")
    numbers = [i + 1 for i, s in enumerate(lines) if i > 0 and s.strip()]
    if not numbers:
        raise DataFormatError(f"{path}: no data rows after the header")
    fields = [lines[n - 1].split(",") for n in numbers]
    for n, f in zip(numbers, fields, strict=True):
        if len(f) != len(header):
            raise DataFormatError(f"{path}: line {n}: {len(f)} fields, the header has {len(header)}")
    out: dict[str, np.ndarray] = {}
    for name, kind in [(c, float) for c in columns] + [(c, int) for c in int_columns]:
        j = header.index(name)
        raw = [f[j].strip() for f in fields]
        try:
            values = np.array([kind(s) for s in raw], dtype=np.float64 if kind is float else np.int64)
        except (ValueError, OverflowError):
            k = next(k for k, s in enumerate(raw) if not _parses(s, kind))
            raise DataFormatError(f"{path}: line {numbers[k]}: column {name!r}: not a number: {raw[k]!r}") from None
        if kind is float and not np.all(np.isfinite(values)):
            k = int(np.flatnonzero(~np.isfinite(values))[0])
            raise DataFormatError(f"{path}: line {numbers[k]}: column {name!r} is {raw[k]!r} (NaN or inf)")
        out[name] = values
    for name in text_columns:
        out[name] = np.array([f[header.index(name)].strip() for f in fields])
    if time_column is not None:
        t = out[time_column]
        if t.size > 1 and np.any(np.diff(t) <= 0):
            k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
            raise DataFormatError(f"{path}: line {numbers[k]}: timestamps out of order ({t[k]} after {t[k - 1]})")
    return out


def _parses(text: str, kind: type) -> bool:
    try:
        kind(text)
    except (ValueError, OverflowError):
        return False
    return True
