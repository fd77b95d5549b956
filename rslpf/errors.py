"""Exceptions raised by rslpf. Every message names the offending file (and line or frame)."""

from __future__ import annotations


class RslpfError(Exception):
    """Base class of every error rslpf raises on bad input."""


class DataFormatError(RslpfError):
    """A file exists but its content does not match the expected format."""


class ConfigError(RslpfError):
    """A configuration, checkpoint or argument is inconsistent."""


class UnknownDriveError(RslpfError):
    """A drive name or path that rslpf cannot resolve."""


class OutsideMapError(RslpfError):
    """A satellite crop (or a pose) falls outside the map's extent."""


class ShapeError(RslpfError):
    """An array or image of the wrong shape, size or resolution."""
