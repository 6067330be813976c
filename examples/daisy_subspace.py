"""MOESP, N4SID, CVA and the book's robust algorithm on the DaISy data sets (seed Sec. 2.5).

First, the five application sets of Van Overschee & De Moor (1996), Table 6.1
(dryer, glassfurnace, robot_arm, evaporator, thermic_res_wall;
``plantwise.data.daisy.BOOK_RESULTS``): each weighting at the book's order and
horizon, identified on the book's first samples, scored by the book's relative
error (eq. 6.5, :func:`plantwise.identify.relative_error`) on the identification
and validation parts, next to the published ``subid`` errors.

Then every DaISy set of the shared data (the book's sets, powerplant and
CD_player_arm with ``--quick``): the raw data are detrended (constant), the first
2/3 are the estimation data and the last 1/3 the validation data. Each of the
four weightings identifies a model with ``method="gram"``, the horizon
``i = min(10, i_max)`` with i_max the largest horizon the estimation data allow,
and the order chosen by the default criterion (Bauer's SVC). The full run adds a
table with one fixed order per MIMO set (``FIXED_ORDERS``).

On the validation data it reports the one-step Kalman prediction fit and the
simulation fit (NRMSE %, per output, averaged over the outputs). Both start
from a zero state: the simulation therefore carries the transient of the
unknown initial state (long for slow or lightly damped plants), the predictor
only a short one (its poles are those of A - K C). No samples are discarded.
Unstable estimates and errors are reported as such, not dropped.

Writes figures and ``table.md`` under ``examples/output/daisy_subspace/`` (or ``--output``);
the full run also writes ``docs/subspace_daisy.md``.

Last line printed: one JSON object with ``sets`` (the book's sets run), ``robust_max_abs_diff_pp``
(largest difference of subid from the book's 20 published errors, percentage points; the book
table also has SSEST, the prediction-error refinement of subid),
``moesp_close``, ``n4sid_close``, ``cva_close`` (the book's sets on which each of the four
errors of that method is within 3 points or 20 % of the book's), ``failures`` (runs that raised
an error, over every table), ``flagged`` (runs with a warning or an unstable model), ``book``
(set -> weighting -> the four errors), ``method``, ``fraction_estimation``, ``seconds_total``,
``default_order`` (set -> weighting -> fits, order, horizon) and ``fixed_order`` (full run only).

Usage::

    python examples/daisy_subspace.py --quick
    python examples/daisy_subspace.py [--sets NAME ...] [--output DIR]
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import math
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plantwise.data import IOData
from plantwise.data.daisy import BOOK_RESULTS, DAISY_SETS, load_daisy
from plantwise.errors import PlantwiseError, PlantwiseWarning
from plantwise.identify import relative_error, ssest, subspace_id
from plantwise.models import nrmse_fit
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

REPOSITORY = Path(__file__).resolve().parents[1]
DOC = REPOSITORY / "docs" / "subspace_daisy.md"
WEIGHTINGS = ("moesp", "n4sid", "cva", "subid")
MAX_HORIZON = 10
ESTIMATION_FRACTION = 2 / 3
# One order per set for the second table, read off the singular values and exploratory fits; the
# validation fits of that table are therefore somewhat optimistic.
FIXED_ORDERS = {"powerplant": 4, "glassfurnace": 8, "evaporator": 6, "steamgen": 9, "winding": 6,
                "CD_player_arm": 8, "flexible_structure": 40}
# --quick: the book's sets and these (the MIMO sets of the first tables take minutes).
QUICK_SETS = ("powerplant", "CD_player_arm")
# A method is "close" to the book on a set when each of its four errors is within 3 points or 20 %.
CLOSE_POINTS, CLOSE_RELATIVE = 3.0, 0.2


def gram_available() -> bool:
    """Whether the parsimonious path (``plantwise.linalg.hankel_gram``) is installed yet."""
    try:
        from plantwise.linalg import hankel_gram  # noqa: F401
    except ImportError:
        return False
    return True


def max_horizon(n_samples: int, n_channels: int) -> int:
    """Largest i with j = N - 2i + 1 >= 2 i (m + l) Hankel columns (the rank condition of subspace_id)."""
    return (n_samples + 1) // (2 * (n_channels + 1))


@dataclass
class Row:
    """One identification: data set, method and what came out."""

    name: str
    N: int
    m: int
    l: int
    weighting: str
    horizon: int
    order: int | None = None
    prediction_fit: float | None = None
    simulation_fit: float | None = None
    spectral_radius: float | None = None
    seconds: float | None = None
    status: str = "ok"

    def markdown(self) -> str:
        return (f"| {self.name} | {self.N} | {self.m} | {self.l} | {self.weighting.upper()} | "
                f"{'-' if self.order is None else self.order} | {self.horizon} | "
                f"{_fit_text(self.prediction_fit)} | {_fit_text(self.simulation_fit)} | {self.status} |")

    def summary(self) -> dict:
        return {"order": self.order, "prediction_fit": _rounded(self.prediction_fit),
                "simulation_fit": _rounded(self.simulation_fit), "status": self.status}


def _fit_text(value: float | None) -> str:
    if value is None:
        return "-"
    if not math.isfinite(value):
        return "diverges"
    return f"{value:.1f}" if abs(value) < 1e4 else f"{value:.1e}"


def _rounded(value: float | None) -> float | str | None:
    if value is None:
        return None
    return round(value, 2) if math.isfinite(value) else "diverges"


def mean_fit(y: np.ndarray, y_hat: np.ndarray) -> float:
    """NRMSE fit in percent per output, averaged; -inf when the output overflows."""
    if not np.all(np.isfinite(y_hat)):
        return -math.inf
    return float(np.mean([nrmse_fit(y[:, k], y_hat[:, k]) for k in range(y.shape[1])]))


def identify(name: str, est: IOData, val: IOData, weighting: str, horizon: int, order: int | None,
             method: str) -> tuple[Row, object]:
    """Identify one model and score it on the validation data; failures become the row's status."""
    row = Row(name, est.n_samples + val.n_samples, est.n_inputs, est.n_outputs, weighting, horizon)
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PlantwiseWarning)
        try:
            result = subspace_id(est, order=order, horizon=horizon, weighting=weighting, method=method)
        except PlantwiseError as exc:
            row.status = f"error: {type(exc).__name__}: {exc}"
            return row, None
    row.seconds = time.perf_counter() - start
    row.order = result.order
    row.spectral_radius = float(np.max(np.abs(np.linalg.eigvals(np.asarray(result.model.A)))))
    notes = []
    if row.spectral_radius >= 1.0:
        notes.append(f"unstable (spectral radius {row.spectral_radius:.4f})")
    notes += [str(w.message).split(";")[0] for w in caught
              if issubclass(w.category, PlantwiseWarning) and "unstable" not in str(w.message)]
    with np.errstate(over="ignore", invalid="ignore"):
        if result.K is None:
            notes.append("no Kalman gain: no prediction")
        else:
            row.prediction_fit = mean_fit(val.y, result.predict(val))
        row.simulation_fit = mean_fit(val.y, result.model.simulate(val.u))
    row.status = "; ".join(notes) or "ok"
    return row, result


def run_set(name: str, order_of: dict[str, int] | None, method: str) -> tuple[list[Row], list[object], IOData]:
    data = load_daisy(name).detrend("constant")
    est, val = data.split(ESTIMATION_FRACTION)
    horizon = min(MAX_HORIZON, max_horizon(est.n_samples, data.n_inputs + data.n_outputs))
    order = None if order_of is None else order_of[name]
    pairs = [identify(name, est, val, w, horizon, order, method) for w in WEIGHTINGS]
    return [p[0] for p in pairs], [p[1] for p in pairs], val


def set_figure(name: str, results: list[object], val: IOData, path: Path) -> Path:
    """Singular values of the three weightings, and the first output: measured, predicted, simulated."""
    plt = pyplot()

    fig, (ax_s, ax_y) = plt.subplots(1, 2, figsize=(12, 4.2))
    t = val.time
    ax_y.plot(t, val.y[:, 0], color="black", lw=1.0, label="measured")
    for weighting, result, color in zip(WEIGHTINGS, results, ("tab:blue", "tab:orange", "tab:green", "tab:red")):
        if result is None:
            continue
        s = result.singular_values
        ax_s.semilogy(np.arange(1, s.size + 1), s / s[0], ".-", color=color,
                      label=f"{weighting.upper()} (order {result.order})")
        with np.errstate(over="ignore", invalid="ignore"):
            sim = result.model.simulate(val.u)[:, 0]
        if np.all(np.isfinite(sim)) and np.max(np.abs(sim)) < 20 * np.max(np.abs(val.y[:, 0])):
            ax_y.plot(t, sim, color=color, lw=0.8, label=f"{weighting.upper()} simulated")
        if result.K is not None and weighting == "moesp":
            ax_y.plot(t, result.predict(val)[:, 0], color=color, lw=0.8, ls=":", label="MOESP 1-step predicted")
    ax_s.set_xlabel("index")
    ax_s.set_ylabel("singular value / first")
    ax_s.set_title(f"{name}: weighted singular values")
    ax_s.legend(fontsize=8)
    ax_y.set_xlabel("time [s]" if val.Ts != 1.0 else "sample")
    ax_y.set_ylabel(val.output_names[0])
    ax_y.set_title(f"{name}: validation, first output (zero initial state)")
    ax_y.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


@dataclass
class BookRow:
    """One method on one of the book's application sets: its four relative errors against the book's."""

    name: str
    weighting: str
    errors: tuple[float, ...] | None
    book: tuple[float, ...]
    status: str = "ok"

    def close(self) -> bool:
        return self.errors is not None and all(
            abs(e - b) <= CLOSE_POINTS or abs(e - b) <= CLOSE_RELATIVE * b for e, b in zip(self.errors, self.book))

    def markdown(self) -> str:
        cells = ["-"] * 4 if self.errors is None else [f"{e:.1f} ({b:.1f})" for e, b in zip(self.errors, self.book)]
        return f"| {self.name} | {self.weighting.upper()} | " + " | ".join(cells) + f" | {self.status} |"


def book_rows(name: str) -> list[BookRow]:
    """Every weighting at the book's settings on one set, scored by the book's relative error (eq. 6.5)."""
    book = BOOK_RESULTS[name]
    data = load_daisy(name)
    if book.detrend:
        data = data.detrend("constant")
    n_id = book.identification
    rows = []
    fits = {}
    for weighting in (*WEIGHTINGS, "ssest"):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", PlantwiseWarning)
            try:
                if weighting == "ssest":  # the prediction-error refinement of subid's model
                    fit = ssest(data[:n_id], initial=fits["subid"], feedthrough=True, max_iterations=300)
                else:
                    fit = subspace_id(data[:n_id], book.order, horizon=book.horizon, weighting=weighting)
            except (PlantwiseError, KeyError) as exc:
                rows.append(BookRow(name, weighting, None, book.errors, f"error: {type(exc).__name__}: {exc}"))
                continue
        fits[weighting] = fit
        parts = [(0, n_id), (n_id, data.n_samples)]
        with np.errstate(over="ignore", invalid="ignore"):
            errors = [float(relative_error(fit.model, data, K=fit.noise.K, scored=p).mean()) for p in parts]
            errors += [float(relative_error(fit.model, data, scored=p).mean()) for p in parts]
        notes = [str(w.message).split(";")[0] for w in caught if issubclass(w.category, PlantwiseWarning)]
        rows.append(BookRow(name, weighting, tuple(errors), book.errors, "; ".join(notes) or "ok"))
    return rows


BOOK_HEADER = ("| data set | method | prediction id % (book) | prediction val % (book) | simulation id % (book) | "
               "simulation val % (book) | notes |\n|---|---|---|---|---|---|---|")


def book_table(rows: list[BookRow]) -> str:
    return "\n".join([BOOK_HEADER] + [r.markdown() for r in rows])


HEADER = ("| data set | N | m | l | method | order | horizon | prediction fit % | simulation fit % | notes |\n"
          "|---|---|---|---|---|---|---|---|---|---|")


def table(rows: list[Row]) -> str:
    return "\n".join([HEADER] + [r.markdown() for r in rows])


def document(book: list[BookRow], auto_rows: list[Row], fixed_rows: list[Row], method: str, command: str) -> str:
    method_note = ("" if method == "gram" else
                   f" (`method=\"{method}\"` here: `plantwise.linalg.hankel_gram` was not installed yet; "
                   "it gives the same models to 1e-8)")
    parts = [
        "# Subspace identification on the DaISy data sets",
        "",
        "Made by `" + command + "` (plantwise " + _version() + "). Each data set is detrended "
        "(constant), split into the first 2/3 for estimation and the last 1/3 for validation, and "
        "identified by `plantwise.identify.subspace_id` with the four weightings, "
        f"`method=\"gram\"`{method_note}, horizon `i = min({MAX_HORIZON}, i_max)` (i_max: the largest "
        "horizon the estimation data allow, `j >= 2 i (m + l)` Hankel columns) and the default order "
        "criterion (Bauer's SVC on the canonical correlations). Fits are NRMSE % "
        "(`plantwise.models.nrmse_fit`) per output on the validation data, averaged over the outputs: "
        "the one-step Kalman prediction (`SubspaceEstimate.predict`) and the simulation from the inputs "
        "alone. Both start from a zero state and no samples are discarded, so the simulation fit "
        "includes the transient of the unknown initial state (the predictor's transient is short). "
        "Unstable estimates and errors stay in the table, marked in the notes column.",
        "",
        "Data: B. De Moor, P. De Gersem, B. De Schutter, W. Favoreel, \"DAISY: A database for "
        "identification of systems\", Journal A, 38(3):4-5, 1997.",
        "",
        "## The book's application sets",
        "",
        "Van Overschee & De Moor (1996), Table 6.1: each set at the book's order n and horizon i, "
        "identified on the book's first samples (means removed where the book detrends), scored on the whole "
        "record by the book's relative error (eq. 6.5, `plantwise.identify.relative_error`: initial state by "
        "least squares on the first 3n samples, per output 100 sqrt(sum of squared errors over the part) / "
        "sqrt(sum of y^2 over the whole record), clipped at 100, mean over the outputs; prediction by the "
        "Kalman predictor). In parentheses the book's `subid` errors. SUBID is the book's robust combined "
        "algorithm (`weighting=\"subid\"`); N4SID and CVA find A, C, B, D and K from the state sequences by "
        "the same robust steps, MOESP by shift invariance. SSEST refines SUBID's model by prediction error "
        "(`plantwise.identify.ssest`, data-driven local coordinates, D estimated): it lowers the one-step "
        "prediction error on the identification part, which is what it minimizes; the simulation error may "
        "rise.",
        "",
        book_table(book),
        "",
        "On robot_arm (nearly noise-free) two methods miss the book's row. MOESP and CVA refit B and D "
        "in predictor form (`input_estimate=\"auto\"`, MATLAB's prediction focus): their one-step errors "
        "are below the book's, their simulation errors above it; with the robust algorithm's B and D "
        "(`input_estimate=\"moesp\"` for CVA) CVA reproduces the book's 4.5 / 2.4. The N4SID weighting "
        "(W1 = W2 = I) keeps the colour of the input in the singular values, which then show no gap at "
        "the book's order 4 (1, 0.157, 0.044, 0.037, 0.025, 0.012 relative), so its Gamma_i is poor: its A "
        "is unstable from the state sequences (spectral radius 1.20) and simulates at 32 % from shift "
        "invariance; MOESP's and SUBID's weighting (W2 = Pi_perp(U_f)) has the gap (1, 0.977, 0.150, "
        "0.140, 0.0018).",
        "",
        "## Order by the default criterion",
        "",
        table(auto_rows),
        "",
    ]
    if fixed_rows:
        parts += [
            "## Fixed order per data set",
            "",
            "The same runs with one fixed order per set (" +
            ", ".join(f"{k} {v}" for k, v in FIXED_ORDERS.items()) +
            "), read off the singular values and exploratory runs, so these validation fits are "
            "somewhat optimistic.",
            "",
            table(fixed_rows),
            "",
        ]
    parts += [
        "## What plantwise does differently from nfoursid and SIPPY",
        "",
        "nfoursid and SIPPY form the full block-Hankel data matrix, 2i(m+l) rows by about N columns, "
        "and factor it (nfoursid with a Python loop filling the dense array, then a full SVD with an "
        "N x N factor). plantwise never forms it: one pass over the data accumulates the lagged "
        "correlations into the (2i(m+l))^2 Gram matrix H H^T, its Cholesky factor takes the place of "
        "the LQ factor of H, and everything after (oblique and orthogonal projections, weighted SVD, "
        "A and C, B and D, the Kalman gain) works on matrices of size O((m+l) i), "
        "so memory does not grow with N. When the Gram is not numerically positive definite it falls "
        "back to a streaming TSQR of Hankel chunks, which does not square the condition number. "
        "`examples/subspace_scalability.py` measures the difference.",
        "",
    ]
    return "\n".join(parts)


def _version() -> str:
    from importlib.metadata import version

    return version("plantwise")


def main(argv: list[str] | None = None) -> dict:
    parser = ScriptParser(__doc__, __file__, quick="default-criterion table only; no docs/subspace_daisy.md")
    parser.add_argument("--sets", nargs="*", default=list(DAISY_SETS), choices=list(DAISY_SETS))
    args = parser.parse_args(argv)
    method = "gram" if gram_available() else "hankel"
    if method != "gram":
        print("note: plantwise.linalg.hankel_gram is not available yet; using method='hankel'", file=sys.stderr)
    book = [row for name in BOOK_RESULTS if name in args.sets for row in book_rows(name)]
    auto_rows: list[Row] = []
    fixed_rows: list[Row] = []
    sets = [n for n in args.sets if not args.quick or n in BOOK_RESULTS or n in QUICK_SETS]
    for name in sets:
        rows, results, val = run_set(name, None, method)
        auto_rows += rows
        set_figure(name, results, val, args.output / f"{name}.png")
        if not args.quick and name in FIXED_ORDERS:
            rows, results, val = run_set(name, FIXED_ORDERS, method)
            fixed_rows += rows
            set_figure(name, results, val, args.output / f"{name}_fixed_order.png")
    command = "python examples/daisy_subspace.py" + (" --quick" if args.quick else "")
    text = document(book, auto_rows, fixed_rows, method, command)
    (args.output / "table.md").write_text(text)
    if not args.quick:
        DOC.write_text(text)
    print(book_table(book))
    print()
    print(table(auto_rows))
    if fixed_rows:
        print()
        print(table(fixed_rows))
    summary = {
        "method": method,
        "fraction_estimation": round(ESTIMATION_FRACTION, 4),
        "seconds_total": round(sum(r.seconds or 0.0 for r in auto_rows + fixed_rows), 2),
        "sets": len({r.name for r in book}),
        "robust_max_abs_diff_pp": (None if not book else round(max(
            (abs(e - b) for r in book if r.weighting == "subid" for e, b in zip(r.errors or (math.inf,), r.book)),
            default=math.inf), 3)),
        **{f"{w}_close": sum(r.close() for r in book if r.weighting == w) for w in WEIGHTINGS if w != "subid"},
        "failures": sum(r.status.startswith("error") for r in auto_rows + fixed_rows + book),
        "flagged": sum(r.status != "ok" for r in auto_rows + fixed_rows),
        "default_order": {n: {r.weighting: r.summary() | {"horizon": r.horizon} for r in auto_rows if r.name == n}
                          for n in sets},
        "book": {r.name: {} for r in book},
    }
    for r in book:
        summary["book"][r.name][r.weighting] = None if r.errors is None else [round(e, 2) for e in r.errors]
    if fixed_rows:
        summary["fixed_order"] = {n: {r.weighting: r.summary() for r in fixed_rows if r.name == n}
                                  for n in FIXED_ORDERS if n in sets}
    print_headline(summary)
    return summary


if __name__ == "__main__":
    main()
