"""loaders: MCAP logs, ROS 2 bags and RL rollouts in; frames out.

- :class:`loaders.writer.LogWriter` / :func:`loaders.writer.open_log` write the
  ecmp_viz log format (``loaders/SCHEMA.md``);
- :class:`loaders.reader.LogReader` streams it (random access, truncation recovery);
- :func:`loaders.ros2.import_ros2_bag` and :func:`loaders.rollout.import_rollout`
  convert other robots' data into it (they import pinocchio; import them explicitly).
"""

from loaders.reader import LogReader
from loaders.schema import SCHEMA_VERSION, ContactSpec, LogMeta
from loaders.writer import BackgroundLogWriter, LogWriter, open_log

__all__ = [
    "SCHEMA_VERSION",
    "BackgroundLogWriter",
    "ContactSpec",
    "LogMeta",
    "LogReader",
    "LogWriter",
    "open_log",
]
