"""Input/output data: the :class:`IOData` container, its readers and writers, excitation signals."""

from plantwise.data.iodata import IOData, Trend, merge_experiments
from plantwise.data.signals import idinput

__all__ = ["IOData", "Trend", "merge_experiments", "idinput"]
