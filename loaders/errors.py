"""Typed errors and warnings of the loaders (logs, ROS 2 bags, RL rollouts).

Every error derives from :class:`ecmp_viz.errors.EcmpVizError` and carries the
file it is about, so the CLI can print one line naming the file and the problem.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from ecmp_viz.errors import EcmpVizError


class LoaderError(EcmpVizError):
    """Root of the loader errors.

    Attributes:
        path: the file the error is about (``"<stream>"`` when there is none).
    """

    def __init__(self, path: str | Path, message: str) -> None:
        self.path = str(path)
        super().__init__(f"{self.path}: {message}")


class LogFormatError(LoaderError, ValueError):
    """A log file cannot be read as an ecmp_viz log.

    Attributes:
        path: the file.
        what: what is wrong, in words.
    """

    def __init__(self, path: str | Path, what: str) -> None:
        self.what = what
        super().__init__(path, what)


class EmptyLogError(LogFormatError):
    """The file is empty (0 bytes)."""

    def __init__(self, path: str | Path) -> None:
        super().__init__(path, "file is empty (0 bytes)")


class NotMcapError(LogFormatError):
    """The file does not start with the MCAP magic bytes."""

    def __init__(self, path: str | Path, head: bytes) -> None:
        self.head = head
        super().__init__(path, f"not an MCAP file (starts with {head[:8]!r})")


class MissingChannelsError(LogFormatError):
    """The MCAP file lacks channels an ecmp_viz log must have.

    Attributes:
        missing: topics that are missing.
        found: topics the file does have.
    """

    def __init__(self, path: str | Path, missing: Iterable[str], found: Iterable[str]) -> None:
        self.missing = tuple(missing)
        self.found = tuple(found)
        found_s = ", ".join(self.found) if self.found else "none"
        super().__init__(
            path,
            f"not an ecmp_viz log: missing channel(s) {', '.join(self.missing)} "
            f"(channels found: {found_s})",
        )


class SchemaVersionError(LogFormatError):
    """The log was written with a schema version this reader does not support.

    Attributes:
        found: the version string in the file.
        supported: the version this reader implements.
    """

    def __init__(self, path: str | Path, found: str, supported: str) -> None:
        self.found = found
        self.supported = supported
        super().__init__(
            path,
            f"schema version {found!r} is not supported (this reader reads {supported!r} "
            "and older minor versions of the same major version); upgrade ecmp-viz",
        )


class FrameRecordError(LogFormatError):
    """One message of one frame has a missing or malformed field.

    Attributes:
        topic: channel topic of the message.
        field: name of the offending field.
        log_time_ns: time stamp of the message.
    """

    def __init__(
        self, path: str | Path, topic: str, field: str, log_time_ns: int, message: str
    ) -> None:
        self.topic = topic
        self.field = field
        self.log_time_ns = log_time_ns
        super().__init__(path, f"{topic} at log_time_ns={log_time_ns}: field {field!r}: {message}")


class LogWriteError(LoaderError, ValueError):
    """A record handed to :class:`loaders.writer.LogWriter` is malformed.

    Attributes:
        topic: the channel the record was meant for.
        field: name of the offending field.
    """

    def __init__(self, path: str | Path, topic: str, field: str, message: str) -> None:
        self.topic = topic
        self.field = field
        super().__init__(path, f"{topic}: field {field!r}: {message}")


class MappingError(LoaderError, ValueError):
    """An importer mapping (TOML) or its data names something that does not exist.

    Attributes:
        field: the mapping key that is wrong (e.g. ``"topics.joint_states"``).
        valid: the names that would have been accepted (may be empty).
    """

    def __init__(
        self, path: str | Path, field: str, message: str, valid: Iterable[str] = ()
    ) -> None:
        self.field = field
        self.valid = tuple(valid)
        tail = f" (valid: {', '.join(self.valid)})" if self.valid else ""
        super().__init__(path, f"{field}: {message}{tail}")


class RolloutError(LoaderError, ValueError):
    """An RL rollout file is malformed (missing array, wrong shape, ...)."""


class LogWarning(UserWarning):
    """Root of the loader warnings: data could be read, but not all of it."""


class LogTruncatedWarning(LogWarning):
    """A log ended early (crash, cut copy); complete frames before the cut were kept."""


class LogDamagedWarning(LogWarning):
    """Chunks of a log were damaged (CRC, codec, garbled records) and skipped; the
    frames of every intact chunk were kept, and the warning says how many were lost."""


class LogIncompleteFramesWarning(LogWarning):
    """Some ticks lack a message a frame needs (e.g. ``/ecmp/contacts``); they were dropped."""


class ImporterWarning(LogWarning):
    """An importer had to guess or drop something (e.g. samples without a base pose)."""
