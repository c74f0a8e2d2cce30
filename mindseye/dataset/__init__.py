"""The episode dataset: MCAP shards plus a Parquet index, declared once in :mod:`.format`."""

from mindseye.dataset.format import CHANNELS, FORMAT_VERSION, INDEX_COLUMNS, SIDE_TABLES, Channel, Column, index_schema
from mindseye.dataset.reader import Dataset, Episode, PoseTrack, read_info
from mindseye.dataset.tables import gather_rows, write_config, write_index, write_info, write_table
from mindseye.dataset.writer import EpisodeRecorder, RotatingShardWriter, ShardWriter

__all__ = [
    "CHANNELS",
    "FORMAT_VERSION",
    "INDEX_COLUMNS",
    "SIDE_TABLES",
    "Channel",
    "Column",
    "Dataset",
    "Episode",
    "EpisodeRecorder",
    "PoseTrack",
    "RotatingShardWriter",
    "ShardWriter",
    "gather_rows",
    "index_schema",
    "read_info",
    "write_config",
    "write_index",
    "write_info",
    "write_table",
]
