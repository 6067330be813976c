"""Input/output data: the :class:`IOData` container, its readers and writers, chunk sources, excitation signals.

- :class:`IOData` (module :mod:`plantwise.data.iodata`): the container; its DataFrame, CSV
  and Parquet conversions are those of :mod:`plantwise.data.frames` and
  :mod:`plantwise.data.files` (one Parquet reader, shared with :class:`ParquetSource`);
- :class:`SignalLayout`: the input and output channels of a data set, used by IOData and
  every source;
- :func:`excitation_spectrum` (:mod:`plantwise.data.spectrum`): the input spectrum and bands
  that every estimate records in its provenance, for merging;
- historian records (:mod:`plantwise.data.historian`: :func:`read_historian`, gaps split into
  experiments) and data-quality screening (:mod:`plantwise.data.screening`: :func:`screen`);
- chunk sources (:mod:`plantwise.data.sources`) implementing the chunk protocol of
  :mod:`plantwise.linalg.chunks` (:class:`ExperimentSource`, :class:`ChunkSource`,
  :class:`Chunk`), and :func:`as_chunk_source`, which turns user data into one.
"""

from plantwise.data.daisy import load_daisy
from plantwise.data.historian import RecordEvent, Segment, Segmentation, read_historian, segment_record
from plantwise.data.iodata import IOData, Trend, as_iodata, merge_experiments
from plantwise.data.screening import DEFECT_KINDS, Defect, Screening, screen
from plantwise.data.signals import idinput
from plantwise.data.spectrum import ExcitationSpectrum, excitation_spectrum
from plantwise.data.sources import (
    ArraySource,
    HDF5Source,
    ParquetSource,
    StreamSource,
    ZarrSource,
    as_chunk_source,
)
from plantwise.linalg.chunks import Chunk, ChunkSource, ExperimentSource, SignalLayout

__all__ = [
    "IOData", "Trend", "SignalLayout", "merge_experiments", "as_iodata", "idinput", "load_daisy", "ExcitationSpectrum", "excitation_spectrum",
    "as_chunk_source", "ChunkSource", "ExperimentSource", "Chunk",
    "ArraySource", "ParquetSource", "HDF5Source", "ZarrSource", "StreamSource",
    "read_historian", "segment_record", "Segmentation", "Segment", "RecordEvent",
    "screen", "Screening", "Defect", "DEFECT_KINDS",
]
