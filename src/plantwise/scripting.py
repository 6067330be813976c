"""The frame every example and benchmark shares: BLAS threads, arguments, figures, the last line.

An example (``examples/<name>.py``) reproduces a result of the seed and saves its figures under
``examples/output/<name>/``; a benchmark (``benchmarks/<name>.py``) measures and writes its JSON
under ``benchmarks/results/``. Every script takes ``--quick`` (a short run) and ``--output DIR``
(its folder instead of the default), and prints as its last line one JSON object with its
headline figures, whose keys its docstring names; ``tests/architecture/test_scripts.py`` and
``benchmarks/architecture_parity.py`` read that line.

This module imports only the standard library: a script calls :func:`single_threaded_blas` before
it imports NumPy, because OpenBLAS reads its thread count once, when NumPy loads it. (Scripts that
keep the library's default, or set the threads of their child processes themselves, do not call it.)

Examples
--------
The top and bottom of a script::

    from plantwise.scripting import single_threaded_blas

    single_threaded_blas()

    import numpy as np

    from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

    def main(argv=None):
        parser = ScriptParser(__doc__, __file__, quick="10 runs instead of 100")
        parser.add_argument("--runs", type=int, default=None)
        args = parser.parse_args(argv)
        ...
        return print_headline({"runs": runs, "fit": np.median(fits)})
"""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "BLAS_THREAD_VARIABLES",
    "ScriptParser",
    "default_output",
    "json_ready",
    "print_headline",
    "pyplot",
    "save_figure",
    "single_threaded_blas",
]

BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def single_threaded_blas() -> None:
    """Use one BLAS thread unless the environment already sets a thread count.

    The matrices of the examples are small, and on a shared machine threaded OpenBLAS made the
    same calls many times slower, and erratically. Call this before NumPy is imported: OpenBLAS
    reads the variables once, when it loads. Child processes inherit them.

    Returns
    -------
    None
        ``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS`` and ``MKL_NUM_THREADS`` are ``"1"`` in
        ``os.environ`` where they were not set.
    """
    for variable in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(variable, "1")


def default_output(script: str | Path) -> Path:
    """The folder a script writes to by default.

    Parameters
    ----------
    script : str or Path
        The script's file (``__file__``).

    Returns
    -------
    Path
        ``benchmarks/results`` for a script in ``benchmarks/``, otherwise ``output/<name>``
        next to the script (``examples/output/<name>``).
    """
    path = Path(script).resolve()
    if path.parent.name == "benchmarks":
        return path.parent / "results"
    return path.parent / "output" / path.stem


class ScriptParser(argparse.ArgumentParser):
    """Command line of an example or benchmark: ``--quick``, ``--output DIR`` and its own arguments.

    Add the script's own arguments with ``add_argument``; :meth:`parse_args` creates the output
    folder.

    Parameters
    ----------
    doc : str
        The script's docstring; its first line is the description of ``--help``.
    script : str or Path
        The script's file (``__file__``); sets the default of ``--output``
        (:func:`default_output`).
    quick : str
        What ``--quick`` shortens (its help text), e.g. ``"20 runs instead of 100"``.
    """

    def __init__(self, doc: str, script: str | Path, *, quick: str) -> None:
        super().__init__(description=doc.strip().splitlines()[0])
        output = default_output(script)
        self.add_argument("--quick", action="store_true", help=quick)
        self.add_argument("--output", type=Path, default=output,
                          help=f"folder for the figures and the JSON (default {output})")

    def parse_args(self, args: Sequence[str] | None = None,  # type: ignore[override]
                   namespace: argparse.Namespace | None = None) -> argparse.Namespace:
        """Parse the command line and create the output folder.

        Parameters
        ----------
        args : sequence of str, optional
            The arguments; ``sys.argv[1:]`` by default.
        namespace : argparse.Namespace, optional
            Object to fill, as in :meth:`argparse.ArgumentParser.parse_args`.

        Returns
        -------
        argparse.Namespace
            The arguments; ``output`` is a :class:`~pathlib.Path` to an existing folder.
        """
        parsed = super().parse_args(args, namespace)
        parsed.output.mkdir(parents=True, exist_ok=True)
        return parsed


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend: the scripts write figures to files, without a display.

    Returns
    -------
    module
        ``matplotlib.pyplot``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: Path, *, dpi: int = 120) -> Path:
    """Write a figure to ``path`` (creating its folder) and close it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : Path
        The file, usually in the script's output folder; its suffix sets the format.
    dpi : int, default 120
        Resolution.

    Returns
    -------
    Path
        ``path``.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path


def json_ready(value: Any) -> Any:
    """``value`` with NumPy scalars and arrays turned into Python numbers and (nested) lists.

    Parameters
    ----------
    value : object
        Numbers, strings, ``None``, NumPy scalars or arrays, and mappings, lists and tuples of
        these.

    Returns
    -------
    object
        The same structure of ``dict``, ``list``, ``int``, ``float``, ``bool``, ``str`` and
        ``None``, which :func:`json.dumps` writes.
    """
    if isinstance(value, Mapping):
        return {json_ready(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if hasattr(value, "tolist"):  # NumPy scalar or array; checked by name, as NumPy is not imported here
        return value.tolist()
    return value


def print_headline(headline: Mapping[str, Any]) -> dict[str, Any]:
    """Print a script's headline figures as one line of JSON: the script's last line.

    Parameters
    ----------
    headline : mapping
        The figures, by the keys the script's docstring names; values as for :func:`json_ready`.

    Returns
    -------
    dict
        ``headline`` as printed (:func:`json_ready`).
    """
    ready = json_ready(headline)
    print(json.dumps(ready), flush=True)
    return ready
