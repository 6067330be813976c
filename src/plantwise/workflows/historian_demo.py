"""A historian export of the demo plant: routine closed-loop operation with the defects real records have.

:func:`historian_record` runs the demo plant under pressure control
(:func:`plantwise.workflows.steam_network.closed_loop_record`) with quiet stretches in which nobody
moves anything, and then damages the measurements as a plant historian does: rows missing (gaps),
values missing while a sensor is off line (NaN), a sensor frozen at its last value, single-sample
outliers, and a fuel valve saturated at the largest fuel the record reaches. It returns the export
as a table with a date-time column, and the log of every defect (kind, signal, sample range), the
oracle of the screening (:func:`plantwise.data.read_historian`, :func:`plantwise.data.screen`).
The defects sit in disjoint slots, away from each other and from the quiet stretches.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from plantwise.data import IOData
from plantwise.errors import DataError
from plantwise.validation import check_order, check_rng
from plantwise.workflows.steam_network import NetworkSpec, closed_loop_record

__all__ = ["historian_record", "HISTORIAN_EPOCH", "DEFECTS_PER_MILLION"]

HISTORIAN_EPOCH = pd.Timestamp("2026-11-01", tz="UTC")
"""Time of the record's first row."""

DEFECTS_PER_MILLION = {"gap": 12, "offline": 12, "frozen": 12, "outlier": 80, "saturation": 4}
"""Defects injected per 10^6 samples (at least 3, 3, 3, 10 and 2)."""

_LEAST = {"gap": 3, "offline": 3, "frozen": 3, "outlier": 10, "saturation": 2}
_LENGTHS = {"gap": (2, 601), "offline": (5, 301), "frozen": (100, 2001), "outlier": (1, 2), "saturation": (300, 1501)}


def historian_record(spec: NetworkSpec, n_samples: int, seed: Any = 0, fuel: str | None = None
                     ) -> tuple[pd.DataFrame, list[dict[str, Any]], IOData]:
    """The damaged export, the log of its defects, and the clean record.

    Parameters
    ----------
    spec : NetworkSpec
        The plant (:func:`plantwise.workflows.network_spec`).
    n_samples : int
        Seconds of operation (Ts = 1 s); at least 20,000.
    seed : int or numpy.random.Generator
        Source of the operation, the quiet stretches and the defects.
    fuel : str, optional
        The fuel input whose valve saturates; the first boiler's by default.

    Returns
    -------
    export : pandas.DataFrame
        ``time`` (UTC date-times from :data:`HISTORIAN_EPOCH`), the external inputs and every unit
        output ``unit.signal``; the gap rows are missing, off-line values are NaN.
    log : list of dict
        One entry per defect: ``kind`` (``"gap"`` for missing rows and off-line values alike,
        ``"frozen"``, ``"outlier"``, ``"saturation"``, ``"quiet"``), ``channel`` (None for gaps of
        whole rows and quiet stretches), ``start`` and ``stop`` (samples from the first row).
    clean : IOData
        The record before the damage (quiet stretches included).

    Raises
    ------
    DataError
        Fewer than 20,000 samples.

    Examples
    --------
    >>> from plantwise.workflows import network_spec
    >>> export, log, clean = historian_record(network_spec(houses=1), 20_000)
    >>> sorted({d["kind"] for d in log})
    ['frozen', 'gap', 'outlier', 'quiet', 'saturation']
    """
    n_samples = check_order(n_samples, "n_samples", 20_000, DataError)
    gen = check_rng(seed)
    quiet = []
    start = int(gen.integers(5_000, 15_000)) if n_samples < 100_000 else int(gen.integers(20_000, 40_000))
    while start + 5000 < n_samples - 1000:
        length = int(gen.integers(2000, 5001))
        quiet.append((start, start + length))
        start += length + int(gen.integers(60_000, 120_000))
    clean = closed_loop_record(spec, n_samples, seed=gen, name="historian", quiet=quiet)
    channels = [*clean.input_names, *clean.output_names]
    values = np.hstack([clean.u, clean.y])
    fuel = fuel or clean.input_names[0]
    busy = np.zeros(n_samples, bool)
    for a, b in quiet:
        busy[max(0, a - 200):b + 200] = True
    log: list[dict[str, Any]] = [{"kind": "quiet", "channel": None, "start": a, "stop": b} for a, b in quiet]
    step_scale = 1.4826 * np.median(np.abs(np.diff(values, axis=0)), axis=0)
    top = float(np.max(values[:, channels.index(fuel)]))
    drop = np.zeros(n_samples, bool)
    for kind, per_million in DEFECTS_PER_MILLION.items():
        for _ in range(max(_LEAST[kind], int(round(per_million * n_samples / 1e6)))):
            for _attempt in range(1000):
                length = int(gen.integers(*_LENGTHS[kind]))
                start = int(gen.integers(1000, n_samples - length - 1000))
                if not busy[start - 300:start + length + 300].any():
                    break
            busy[start - 300:start + length + 300] = True
            stop = start + length
            c = int(gen.integers(len(channels)))
            if kind == "gap":
                drop[start:stop] = True
                log.append({"kind": "gap", "channel": None, "start": start, "stop": stop})
            elif kind == "offline":
                values[start:stop, c] = np.nan
                log.append({"kind": "gap", "channel": channels[c], "start": start, "stop": stop})
            elif kind == "frozen":
                values[start:stop, c] = values[start, c]
                log.append({"kind": "frozen", "channel": channels[c], "start": start, "stop": stop})
            elif kind == "outlier":
                values[start, c] += gen.choice([-1.0, 1.0]) * gen.uniform(15, 60) * step_scale[c]
                log.append({"kind": "outlier", "channel": channels[c], "start": start, "stop": stop})
            else:
                values[start:stop, channels.index(fuel)] = top
                log.append({"kind": "saturation", "channel": fuel, "start": start, "stop": stop})
    export = pd.DataFrame(values, columns=channels)
    export.insert(0, "time", HISTORIAN_EPOCH + pd.to_timedelta(np.arange(n_samples), unit="s"))
    return export[~drop].reset_index(drop=True), sorted(log, key=lambda d: d["start"]), clean
