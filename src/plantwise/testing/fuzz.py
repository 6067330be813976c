"""Hostile calls of the public API: random shapes, dtypes, NaN/inf, extreme magnitudes, absurd sizes, wrong types.

A call either returns an answer that passes its check or raises a :class:`plantwise.errors.PlantwiseError`,
in bounded time. :func:`run_calls` draws ``n`` calls from :func:`targets` and counts, per module, the
package errors, the other exceptions (with where they were raised), the calls that ran past the time
limit and the answers that failed their check. Used by ``benchmarks/fuzz_api.py`` (a seeded driver) and
``tests/test_fuzz.py`` (hypothesis).
"""

from __future__ import annotations

import signal
import time
import traceback
import warnings
from collections import Counter, defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from plantwise.errors import PlantwiseError

__all__ = ["Hostile", "Target", "targets", "FuzzReport", "call_once", "run_calls"]

_SIZES = (0, 1, 2, 3, 7, 40, 300)
_INTS = (-1, 0, 1, 2, 3, 5, 12, 2**31, 2**62, None, 2.5, "3", True, float("nan"))
_FLOATS = (0.0, -1.0, 1e-300, 1e300, float("nan"), float("inf"), None, "x", 1.0, 0.1)


class Hostile:
    """Draws hostile arguments from one seeded generator."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def pick(self, options: Any) -> Any:
        return options[int(self.rng.integers(len(options)))]

    def chance(self, p: float) -> bool:
        return bool(self.rng.random() < p)

    def int_(self) -> Any:
        return self.pick(_INTS) if self.chance(0.5) else int(self.rng.integers(1, 8))

    def float_(self) -> Any:
        return self.pick(_FLOATS)

    def values(self, shape: tuple[int, ...]) -> np.ndarray:
        kind = self.pick(("normal", "normal", "normal", "zeros", "constant", "huge", "tiny", "int", "complex"))
        x = {"normal": lambda: self.rng.standard_normal(shape), "zeros": lambda: np.zeros(shape),
             "constant": lambda: np.full(shape, 3.0), "huge": lambda: 1e300 * self.rng.standard_normal(shape),
             "tiny": lambda: 1e-300 * self.rng.standard_normal(shape),
             "int": lambda: self.rng.integers(-3, 3, shape),
             "complex": lambda: self.rng.standard_normal(shape) + 1j * self.rng.standard_normal(shape)}[kind]()
        if x.size and self.chance(0.15):
            x = x.astype(float) if not np.iscomplexobj(x) else x
            x.flat[int(self.rng.integers(x.size))] = self.pick((np.nan, np.inf, -np.inf, 1e300))
        return x

    def array(self, rows: int | None = None, cols: int | None = None) -> Any:
        if self.chance(0.05):
            return self.pick((None, "abc", [[1, "x"]], [], 3.0, {"a": 1}))
        n = self.pick(_SIZES) if rows is None else rows
        c = self.pick((0, 1, 1, 2, 3)) if cols is None else cols
        shape = self.pick(((n, c), (n, c), (n,), (n, c, 2))) if self.chance(0.3) else (n, c)
        return self.values(shape)

    def iodata(self) -> Any:
        from plantwise.data import IOData

        if self.chance(0.1):
            return self.pick((None, "data", (self.array(), self.array()), self.array()))
        n = self.pick((3, 12, 40, 300, 600))
        m, l = self.pick((0, 1, 1, 2)), self.pick((1, 1, 2))
        y = self.values((n, l)).real if self.chance(0.9) else self.values((n, l))
        u = self.values((n, m)).real
        try:
            return IOData(np.nan_to_num(y, nan=0.0, posinf=1e300, neginf=-1e300),
                          np.nan_to_num(u, nan=0.0, posinf=1e300, neginf=-1e300) if m else None,
                          allow_constant=True)
        except PlantwiseError:
            return (y, u)

    def matrix(self, n: int) -> np.ndarray:
        kind = self.pick(("stable", "stable", "unstable", "extreme", "zero", "triangular"))
        if kind == "stable":
            A = self.rng.standard_normal((n, n))
            return 0.9 * A / max(np.max(np.abs(np.linalg.eigvals(A))), 1e-12) if n else A
        if kind == "unstable":
            return 2.0 * np.eye(n) + self.rng.standard_normal((n, n))
        if kind == "extreme":
            A = np.diag(self.rng.uniform(-0.9, 0.9, n))
            if n > 1:
                A[0, -1] = self.pick((1e150, 1e200, 1e-200))
            return A
        if kind == "zero":
            return np.zeros((n, n))
        return np.triu(self.rng.uniform(-0.9, 0.9, (n, n)) * self.pick((1.0, 1e100)))

    def statespace(self, wrong_types: bool = True) -> Any:
        """A StateSpace (stable, unstable, extreme, empty), or with ``wrong_types`` sometimes something else."""
        from plantwise.models import ARX, StateSpace

        if wrong_types and self.chance(0.08):
            return self.pick((None, "model", 3, ARX(a=[1.0, -0.5], b=[[1.0]], nk=1)))
        n, m, l = self.pick((0, 1, 2, 4)), self.pick((1, 1, 2)), self.pick((1, 2))
        try:
            return StateSpace(self.matrix(n), self.rng.standard_normal((n, m)), self.rng.standard_normal((l, n)),
                              self.pick((np.zeros((l, m)), self.rng.standard_normal((l, m)))),
                              Ts=self.pick((1.0, 1.0, 0.1, None)))
        except PlantwiseError:
            return StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], Ts=1.0)

    def arx_model(self) -> Any:
        from plantwise.models import ARX

        a = np.r_[1.0, self.rng.uniform(-0.5, 0.5, self.pick((0, 1, 2)))]
        b = [self.rng.standard_normal(self.pick((1, 2)))]
        d = a.size - 1 + b[0].size
        cov = self.pick((None, np.eye(d), np.zeros((d, d)), -np.eye(d), 1e300 * np.eye(d)))
        try:
            return ARX(a=a, b=b, nk=self.pick((0, 1, 2)), noise_variance=self.pick((1.0, 0.0, 1e-300)),
                       covariance=cov)
        except PlantwiseError:
            return ARX(a=a, b=b, nk=1)


@dataclass(frozen=True)
class Target:
    """One public callable: how to draw its arguments, and an optional check of its answer."""

    module: str
    name: str
    call: Callable[[Hostile], Any]
    check: Callable[[Any, Any], bool] | None = None


def _identify(name: str) -> Callable[[Hostile], Any]:
    def call(h: Hostile) -> Any:
        from plantwise import identify

        return None, _fit(getattr(identify, name), name, h)
    return call


def _fit(f: Callable[..., Any], name: str, h: Hostile) -> Any:
    """One estimator call with hostile data and structure."""
    data = h.iodata()
    if name == "arx":
        return f(data, h.pick(((h.int_(), h.int_(), h.int_()), (2, 2, 1), (h.int_(), [h.int_()], [1]), None)))
    if name == "fir":
        return f(data, h.pick(((h.int_(), h.int_()), 3, h.int_())))
    if name in ("oe", "armax", "bj"):
        return f(data, h.pick(((1, 1, 1), (h.int_(), h.int_(), h.int_()), ([1], [1], [1]), None)))
    return f(data, h.pick((None, h.int_())), horizon=h.int_())


def _poles_ok(model: Any, poles: Any) -> bool:
    A = np.asarray(model.A.toarray() if hasattr(model.A, "toarray") else model.A)
    if A.size == 0:
        return np.size(poles) == 0
    if np.allclose(A, np.triu(A)):  # the diagonal is the oracle
        return np.allclose(np.sort_complex(np.asarray(poles)), np.sort_complex(np.diag(A).astype(complex)),
                           rtol=1e-8, atol=1e-12 * max(1.0, float(np.max(np.abs(np.diag(A))))))
    return True


def _freqresp_ok(model: Any, result: Any, omega: Any) -> bool:
    if model.Ts is None or model.n_states > 4:
        return True
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    A, B, C, D = (np.asarray(M, dtype=float) for M in (model.A, model.B, model.C, model.D))
    ok = True
    for k, wk in enumerate(w):
        z = np.exp(1j * wk * model.Ts)
        try:
            g = C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D if A.size else D
        except np.linalg.LinAlgError:
            continue
        if np.all(np.isfinite(g)) and np.max(np.abs(g)) < 1e100:
            ok &= bool(np.allclose(result.response[k], g, rtol=1e-6, atol=1e-9 * max(1.0, np.max(np.abs(g)))))
    return ok


def _delayed_ok(model: Any, result: Any, u: Any) -> bool:
    """The delay-free simulation of the inputs shifted by their delays."""
    U = np.asarray(u, dtype=float)
    U = U[:, None] if U.ndim == 1 else U
    shifted = np.zeros_like(U)
    for j, d in enumerate(model.input_delay):
        if d < U.shape[0]:
            shifted[d:, j] = U[:U.shape[0] - d, j]
    with np.errstate(all="ignore"):
        return _simulate_ok(model.delay_free(), result, shifted, None)


def _simulate_ok(model: Any, result: Any, u: Any, x0: Any) -> bool:
    """The recursion x+ = A x + B u, y = C x + D u, from x0, sample by sample."""
    if model.Ts is None or model.n_states > 4 or np.size(u) > 2000:
        return True
    A, B, C, D = (np.asarray(M, dtype=float) for M in (model.A, model.B, model.C, model.D))
    U = np.asarray(u, dtype=float)
    U = U[:, None] if U.ndim == 1 else U
    x = np.zeros(A.shape[0]) if x0 is None else np.asarray(x0, dtype=float).reshape(-1)
    expected = []
    with np.errstate(all="ignore"):
        for row in U:
            expected.append(C @ x + D @ row)
            x = A @ x + B @ row
    expected = np.array(expected).reshape(np.shape(result))
    finite = np.isfinite(expected) & (np.abs(expected) < 1e100)
    return bool(np.allclose(np.asarray(result)[finite], expected[finite], rtol=1e-8,
                            atol=1e-8 * max(1.0, float(np.max(np.abs(expected[finite]), initial=0.0)))))


def _targets() -> list[Target]:
    from plantwise import combine, reduce
    from plantwise.data import IOData, excitation_spectrum, screen, segment_record
    from plantwise.identify import estimate_delay, feedback_test
    from plantwise.linalg.kalman import kalman_gain
    from plantwise.linalg.stability import is_stable
    from plantwise.models import ARX, StateSpace

    out = [Target("identify", name, _identify(name))
           for name in ("arx", "fir", "moesp", "n4sid", "cva", "subid", "ssarx", "oe", "armax")]

    def poles(h: Hostile) -> Any:
        m = h.statespace(False)
        return m, m.poles()

    def freqresp(h: Hostile) -> Any:
        m, w = h.statespace(False), h.pick((h.values((5,)), [0.1, 1.0], [0.0], [], None, "w"))
        return (m, w), m.freqresp(w)

    def simulate(h: Hostile) -> Any:
        m = h.statespace(False)
        u = h.array(cols=getattr(m, "n_inputs", 1))
        x0 = h.pick((None, None, h.array(getattr(m, "n_states", 1), None), ["x"], 1e300))
        return (m, u, x0), m.simulate(u, x0=x0)

    def step(h: Hostile) -> Any:
        return None, h.statespace(False).step(h.int_())

    def impulse(h: Hostile) -> Any:
        return None, h.statespace(False).impulse(h.int_())

    def dcgain(h: Hostile) -> Any:
        return None, h.statespace(False).dcgain()

    def statespace_new(h: Hostile) -> Any:
        n = h.pick((0, 1, 2))
        return None, StateSpace(h.array(n, n), h.array(n, None), h.array(None, n), h.pick((None, h.array())),
                                Ts=h.float_())

    def arx_new(h: Hostile) -> Any:
        return None, ARX(a=h.pick(([1.0, -0.5], h.array(3, None), [], None)), b=h.pick(([[1.0]], [h.array(2, None)])),
                         nk=h.int_(), noise_variance=h.float_())

    def arx_simulate(h: Hostile) -> Any:
        m = h.arx_model()
        return None, m.simulate(h.array(cols=h.pick((1, 2))))

    def arx_freqresp(h: Hostile) -> Any:
        return None, h.arx_model().freqresp(h.pick(([0.1, 1.0], h.values((4,)), None)))

    def bt(h: Hostile) -> Any:
        return None, reduce.balanced_truncation(h.statespace(), h.int_() if h.chance(0.7) else None,
                                                tol=None if h.chance(0.7) else h.float_())

    def hsv(h: Hostile) -> Any:
        return None, reduce.hankel_singular_values(h.statespace())

    def gram(h: Hostile) -> Any:
        return None, reduce.gramians(h.statespace())

    def merge(h: Hostile) -> Any:
        models = [h.arx_model() for _ in range(h.pick((0, 1, 2, 3)))]
        return None, combine.merge(models, structure=h.pick((None, (2, 2, 1), (h.int_(), h.int_(), h.int_()))),
                                   length=h.pick((50, h.int_())))

    def merge_parameters(h: Hostile) -> Any:
        return None, combine.merge_parameters([h.arx_model() for _ in range(h.pick((1, 2)))])

    def equivalent(h: Hostile) -> Any:
        return None, combine.equivalent_data(h.arx_model(), length=h.pick((50, h.int_())),
                                             span=h.pick((None, h.int_())))

    def iodata(h: Hostile) -> Any:
        return None, IOData(h.array(), h.pick((None, h.array())), Ts=h.pick((1.0, h.float_())))

    def spectrum(h: Hostile) -> Any:
        return None, excitation_spectrum(h.array(), Ts=h.pick((1.0, h.float_())))

    def kalman(h: Hostile) -> Any:
        n = h.pick((1, 2))
        return None, kalman_gain(h.matrix(n), h.array(1, n), h.pick((np.eye(n), h.array(n, n))),
                                 h.pick((np.eye(1), h.array(1, 1))))

    def stable(h: Hostile) -> Any:
        A = h.matrix(h.pick((0, 1, 3)))
        return A, is_stable(A, discrete=True)

    def delayed(h: Hostile) -> Any:
        m = h.statespace(False)
        delays = h.pick((h.int_(), [h.int_()] * m.n_inputs, h.float_(), "d", [1.5] * m.n_inputs, None))
        model = StateSpace(m.A, m.B, m.C, m.D, Ts=m.Ts, input_delay=delays)
        u = h.array(cols=m.n_inputs)
        return (model, u), model.simulate(u)

    def segment(h: Hostile) -> Any:
        n = h.pick((0, 1, 5, 200))
        t = h.pick((np.arange(n, dtype=float), h.values((n,)), np.sort(h.values((n,)).real), "t"))
        values = h.pick((h.values((n, 2)), h.array(n, 2), h.array()))
        return None, segment_record(t, values, ["u", "y"], ["u"], ["y"], h.pick((1.0, h.float_())),
                                    fill_gaps=h.pick((0, 3, h.int_())), min_samples=h.pick((2, h.int_())))

    def screening(h: Hostile) -> Any:
        return None, screen(h.iodata(), frozen_samples=h.pick((20, h.int_())), quiet_window=h.pick((50, h.int_())),
                            outlier_threshold=h.pick((8.0, h.float_())))

    def delay(h: Hostile) -> Any:
        return None, estimate_delay(h.iodata(), max_delay=h.pick((5, h.int_())), method=h.pick(("search", "impulse",
                                                                                                 "x")))

    def feedback(h: Hostile) -> Any:
        return None, feedback_test(h.iodata(), lags=h.pick((2, h.int_())), alpha=h.pick((0.01, h.float_())))

    out += [
        Target("models", "StateSpace(input_delay).simulate", delayed, lambda a, r: _delayed_ok(a[0], r, a[1])),
        Target("data", "segment_record", segment), Target("data", "screen", screening),
        Target("identify", "estimate_delay", delay), Target("identify", "feedback_test", feedback),
        Target("models", "StateSpace.poles", poles, lambda a, r: _poles_ok(a, r)),
        Target("models", "StateSpace.freqresp", freqresp, lambda a, r: _freqresp_ok(a[0], r, a[1])),
        Target("models", "StateSpace.simulate", simulate, lambda a, r: _simulate_ok(a[0], r, a[1], a[2])),
        Target("models", "StateSpace.step", step), Target("models", "StateSpace.impulse", impulse),
        Target("models", "StateSpace.dcgain", dcgain), Target("models", "StateSpace", statespace_new),
        Target("models", "ARX", arx_new), Target("models", "ARX.simulate", arx_simulate),
        Target("models", "ARX.freqresp", arx_freqresp),
        Target("reduce", "balanced_truncation", bt), Target("reduce", "hankel_singular_values", hsv),
        Target("reduce", "gramians", gram),
        Target("combine", "merge", merge), Target("combine", "merge_parameters", merge_parameters),
        Target("combine", "equivalent_data", equivalent),
        Target("data", "IOData", iodata), Target("data", "excitation_spectrum", spectrum),
        Target("linalg", "kalman_gain", kalman),
        Target("linalg", "is_stable", stable,
               lambda A, r: r == bool(A.size == 0 or np.max(np.abs(np.linalg.eigvals(A))) < 1 - 1e-6)
               if A.size == 0 or abs(np.max(np.abs(np.linalg.eigvals(A))) - 1) > 1e-6 else True),
    ]
    return out


TARGETS: list[Target] = []


def targets() -> list[Target]:
    """The targets (built on first use: they import most of plantwise)."""
    if not TARGETS:
        TARGETS.extend(_targets())
    return TARGETS


class _Timeout(BaseException):
    pass


def _alarm(signum: int, frame: Any) -> None:
    raise _Timeout()


@dataclass
class FuzzReport:
    """Counts of one run, per module, and where other exceptions came from."""

    calls: Counter = field(default_factory=Counter)
    package_errors: Counter = field(default_factory=Counter)
    other_exceptions: Counter = field(default_factory=Counter)
    timeouts: Counter = field(default_factory=Counter)
    wrong_answers: Counter = field(default_factory=Counter)
    places: dict[str, int] = field(default_factory=lambda: defaultdict(int))

    def totals(self) -> dict[str, int]:
        return {k: sum(getattr(self, k).values()) for k in
                ("calls", "package_errors", "other_exceptions", "timeouts", "wrong_answers")}


def call_once(target: Target, seed: int, time_limit: float = 10.0) -> tuple[str, str | None]:
    """One call: ``("ok" | "package" | "other" | "timeout" | "wrong", where)``."""
    h = Hostile(seed)
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, time_limit)
    start = time.perf_counter()
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            args, result = target.call(h)
        ok = target.check is None or target.check(args, result)
        outcome: tuple[str, str | None] = ("ok", None) if ok else ("wrong", f"{target.name} seed {seed}")
    except _Timeout:
        outcome = ("timeout", f"{target.name} seed {seed}")
    except PlantwiseError:
        outcome = ("package", None)
    except Exception as exc:  # noqa: BLE001 - counting what escapes is the point
        frame = traceback.extract_tb(exc.__traceback__)[-1]
        outcome = ("other", f"{target.name}: {type(exc).__name__} at {frame.filename.split('site-packages/')[-1]}"
                            f":{frame.lineno} (seed {seed})")
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    if outcome[0] != "timeout" and time.perf_counter() - start > time_limit:
        outcome = ("timeout", f"{target.name} seed {seed}")
    return outcome


def run_calls(n: int, seed: int = 0, time_limit: float = 10.0) -> FuzzReport:
    """``n`` hostile calls, targets in turn, seeds from ``seed`` on."""
    report = FuzzReport()
    keys = {"package": "package_errors", "other": "other_exceptions", "timeout": "timeouts", "wrong": "wrong_answers"}
    for k in range(n):
        target = targets()[k % len(TARGETS)]
        kind, where = call_once(target, seed + k, time_limit)
        report.calls[target.module] += 1
        if kind in keys:
            getattr(report, keys[kind])[target.module] += 1
        if where is not None:
            report.places[where.split(" (seed")[0] if kind == "other" else f"{kind}: {target.name}"] += 1
    return report
