"""The command line's bad-input matrix: one breaker per case, each on a private copy of a demo folder.

A case folder holds ``data/`` (the one-house demo: plant.toml and its CSV files), ``models.db`` (a
store filled by a good ``plantwise identify``) and ``out/`` (a good run's output folder). A breaker
spoils something in it and returns the command line to run there and a pattern that the one
``error:`` line must match: the file, unit or signal at fault, and what to do. Every case must end
with exit status 2, that one line and no traceback, and leave the folder bit for bit as it was
after the breaker.
"""

from __future__ import annotations

import hashlib
import sqlite3
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

Case = Callable[[Path], tuple[list[str], str]]

CASES: dict[str, Case] = {}

RUN = ["run", "data/plant.toml", "data/step_test.csv", "data/routine.csv", "--store", "models.db",
       "--output", "out", "--no-report", "--no-progress"]
IDENTIFY = ["identify", "data/plant.toml", "data/step_test.csv", "data/routine.csv", "--store", "models.db"]


def case(function: Case) -> Case:
    CASES[function.__name__.replace("_", " ")] = function
    return function


def digest(folder: Path) -> dict[str, str]:
    """SHA-256 of every file under ``folder`` (SQLite's -wal/-shm files included), by relative path."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text(encoding="utf-8")
    assert old in text, f"{old!r} is not in {path}"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")


def _frame(folder: Path, name: str = "step_test") -> pd.DataFrame:
    return pd.read_csv(folder / "data" / f"{name}.csv")


def _save(frame: pd.DataFrame, folder: Path, name: str = "step_test") -> None:
    frame.to_csv(folder / "data" / f"{name}.csv", index=False)


# ----------------------------------------------------------------------------- data files
@case
def missing_column(folder):
    _save(_frame(folder).drop(columns=["h1_pipe.F"]), folder)
    return RUN, r"step_test\.csv.*missing columns \['h1_pipe\.F'\]"


@case
def missing_data_file(folder):
    return RUN[:3] + ["data/nosuch.csv"] + RUN[4:], r"nosuch\.csv: no such data file"


@case
def binary_csv(folder):
    (folder / "data" / "step_test.csv").write_bytes(bytes(range(256)) * 40)
    return RUN, r"step_test\.csv"


@case
def fake_parquet(folder):
    (folder / "data" / "step_test.parquet").write_bytes(b"PAR1 this is not a parquet file at all" * 10)
    return RUN[:2] + ["data/step_test.parquet"] + RUN[3:], r"step_test\.parquet: cannot read it as parquet"


@case
def header_only_csv(folder):
    path = folder / "data" / "step_test.csv"
    path.write_text(path.read_text().splitlines()[0] + "\n")
    return RUN, r"step_test\.csv.*(no data rows|no samples|header)"


@case
def duplicate_column(folder):
    frame = _frame(folder)
    text = frame.to_csv(index=False).splitlines()
    header = text[0].split(",")
    header[-1] = "h1_pipe.F"  # main.p renamed to a column that exists: two different 'h1_pipe.F'
    (folder / "data" / "step_test.csv").write_text("\n".join([",".join(header)] + text[1:]) + "\n")
    return RUN, r"step_test\.csv.*'h1_pipe\.F'.*(columns? \d+ and \d+|positions? \d+ and \d+)"


@case
def semicolon_separated(folder):
    _save_text = _frame(folder).to_csv(index=False, sep=";")
    (folder / "data" / "step_test.csv").write_text(_save_text)
    return RUN, r"step_test\.csv.*separated by ;"


@case
def spaces_after_commas(folder):
    path = folder / "data" / "step_test.csv"
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0].replace(",", ", ")] + lines[1:]) + "\n")
    return RUN, r"step_test\.csv.*(space|whitespace)"


@case
def swapped_time_rows(folder):
    frame = _frame(folder)
    frame.iloc[[40, 41]] = frame.iloc[[41, 40]].to_numpy()
    _save(frame, folder)
    return RUN, r"step_test\.csv.*(line 4[23]|row).*(order|back)"


@case
def time_gap(folder):
    _save(_frame(folder).drop(index=range(300, 310)), folder)
    return RUN, r"step_test\.csv.*line 30[12].*(gap|step)"


@case
def nan_in_data(folder):
    frame = _frame(folder)
    frame.loc[77, "h1_header.p"] = np.nan
    _save(frame, folder)
    return RUN, r"step_test\.csv.*'h1_header\.p'.*(NaN|missing)"


@case
def all_signals_huge(folder):
    frame = _frame(folder)
    columns = [c for c in frame.columns if c != "time"]
    frame[columns] = frame[columns] * 1e300
    _save(frame, folder)
    return RUN, r"step_test\.csv|h1_\w+|main"


@case
def one_huge_outlier(folder):
    frame = _frame(folder)
    frame.loc[50, "h1_pipe.F"] *= 1e300
    _save(frame, folder)
    return RUN, r"h1_header.*step_test.*outlier.*input 'F'.*sample 50"


# ----------------------------------------------------------------------------- plant description
@case
def unknown_signal(folder):
    _edit(folder / "data" / "plant.toml", '"h1_header.F" = "h1_pipe.F"', '"h1_header.F" = "h1_pipe.Q"')
    return RUN, r"h1_pipe\.Q"


@case
def malformed_toml(folder):
    _edit(folder / "data" / "plant.toml", "[connections]", "[connections")
    return RUN, r"plant\.toml.*line \d+"


@case
def unit_input_not_connected(folder):
    _edit(folder / "data" / "plant.toml", '"h1_pipe.p_out" = "main.p"\n', "")
    return RUN, r"plant\.toml: unit 'h1_pipe'.*'p_out'.*\[connections\]"


@case
def non_ascii_input_name(folder):
    _edit(folder / "data" / "plant.toml", 'inputs = ["FF_h1b1"', 'inputs = ["FF_h1b\u00e91"')
    return RUN, r"FF_h1b\u00e91.*ASCII"


@case
def unit_fed_by_its_own_output(folder):
    _edit(folder / "data" / "plant.toml", '"h1_header.F" = "h1_pipe.F"', '"h1_header.F" = "h1_header.p"')
    return RUN, r"h1_header.*input 'F' equals .*p.*own output.*Connect"


@case
def zero_orders(folder):
    _edit(folder / "data" / "plant.toml", '[identification."h*_header"]\nmethod = "arx"\nna = 1\nnb = [1, 1]',
          '[identification."h*_header"]\nmethod = "arx"\nna = 0\nnb = [0, 0]')
    return RUN, r"h1_header.*(no parameters|at least one)"


@case
def horizon_longer_than_data(folder):
    _edit(folder / "data" / "plant.toml", "horizon = 10", "horizon = 700")
    return RUN, r"h1_boiler\d.*step_test.*horizon"


@case
def unknown_method(folder):
    _edit(folder / "data" / "plant.toml", 'method = "p4sid"', 'method = "magic"')
    return RUN, r"h\*_pipe.*'magic'"


# ----------------------------------------------------------------------------- stores and outputs
@case
def store_is_an_empty_file(folder):
    (folder / "empty.db").write_bytes(b"")
    return ["store", "ls", "empty.db"], r"empty\.db"


@case
def store_is_a_foreign_database(folder):
    with sqlite3.connect(folder / "foreign.db") as conn:
        conn.execute("CREATE TABLE invoices (id INTEGER PRIMARY KEY, amount REAL)")
        conn.execute("INSERT INTO invoices VALUES (1, 9.5)")
    conn.close()
    return ["store", "ls", "foreign.db"], r"foreign\.db.*another application"


@case
def run_into_a_foreign_database(folder):
    store_is_a_foreign_database(folder)
    return RUN[:5] + ["foreign.db"] + RUN[6:], r"foreign\.db.*another application"


@case
def store_is_not_a_database(folder):
    (folder / "notes.db").write_text("meeting notes, not a database\n" * 50)
    return ["store", "ls", "notes.db"], r"notes\.db.*not an SQLite database"


@case
def store_missing(folder):
    return ["store", "ls", "nosuch.db"], r"nosuch\.db"


@case
def store_unknown_name(folder):
    return ["store", "show", "models.db", "nosuch_unit"], r"nosuch_unit"


@case
def store_unknown_version(folder):
    return ["store", "show", "models.db", "h1_header", "--version", "99"], r"h1_header.*99"


@case
def unwritable_store(folder):
    return RUN[:5] + ["/proc/plantwise/models.db"] + RUN[6:], r"cannot write the model store /proc/plantwise"


@case
def design_output_not_writable(folder):
    return (["design", "--unit", "h1_header", "--input", "SF", "--store", "models.db", "--samples", "200",
             "--output", "/proc/plantwise/x.csv"], r"/proc/plantwise")


@case
def design_unknown_input(folder):
    return (["design", "--unit", "h1_header", "--input", "nosuch", "--store", "models.db", "--samples", "200",
             "--output", "x.csv"], r"h1_header.*nosuch")


@case
def assemble_unknown_store(folder):
    return ["assemble", "data/plant.toml", "--store", "nosuch.db"], r"nosuch\.db"


def _identify_instead(breaker: Case) -> Case:
    def spoil(folder: Path) -> tuple[list[str], str]:
        _, pattern = breaker(folder)
        return IDENTIFY, pattern
    return spoil


for _name in ("one huge outlier", "unit fed by its own output", "horizon longer than data", "zero orders",
              "duplicate column", "unit input not connected"):
    CASES[f"identify: {_name}"] = _identify_instead(CASES[_name])


def _as_historian(folder: Path) -> None:
    """Read the estimation files as historian exports: a [data] table in the description."""
    path = folder / "data" / "plant.toml"
    path.write_text(path.read_text(encoding="utf-8") + "\n[data]\nmin_samples = 50\n", encoding="utf-8")


@case
def historian_irregular_stamps(folder):
    _as_historian(folder)
    frame = _frame(folder)
    frame["time"] = np.sort(np.random.default_rng(0).uniform(0, len(frame), len(frame)))
    _save(frame, folder)
    return RUN, r"step_test\.csv: the time stamps are irregular: \d+ of 1200 rows"


@case
def historian_without_time_column(folder):
    _as_historian(folder)
    _save(_frame(folder).drop(columns=["time"]), folder)
    return RUN, r"step_test\.csv: no time column 'time'"


@case
def historian_all_gaps(folder):
    _as_historian(folder)
    frame = _frame(folder)
    frame.loc[frame.index % 10 == 0, "h1_header.p"] = np.nan
    _save(frame, folder)
    return RUN, r"step_test\.csv: no stretch of 50 complete samples"
