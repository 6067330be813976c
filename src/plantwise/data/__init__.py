"""Input/output data: the :class:`IOData` container, its readers and writers, chunk sources, excitation signals."""

from plantwise.data.daisy import load_daisy
from plantwise.data.iodata import IOData, Trend, as_iodata, merge_experiments
from plantwise.data.signals import idinput
from plantwise.data.sources import (
    ArraySource,
    Chunk,
    ChunkSource,
    ExperimentSource,
    HDF5Source,
    ParquetSource,
    StreamSource,
    ZarrSource,
    as_chunk_source,
)

__all__ = [
    "IOData", "Trend", "merge_experiments", "as_iodata", "idinput", "load_daisy",
    "as_chunk_source", "ChunkSource", "ExperimentSource", "Chunk",
    "ArraySource", "ParquetSource", "HDF5Source", "ZarrSource", "StreamSource",
]
