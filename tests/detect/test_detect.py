"""Fault detection: residual generators, change tests, detector APIs, isolation, store flags."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from plantwise.data import IOData
from plantwise.detect import (
    BlockFilter,
    ChiSquareTest,
    CusumTest,
    Detector,
    GLRMeanTest,
    GLRVarianceTest,
    check_rate,
    cusum_threshold,
    flag_suspect,
    is_suspect,
    plant_innovations,
    unit_residuals,
)
from plantwise.errors import DataError, InsufficientDataError
from plantwise.models import StateSpace
from plantwise.plant import Plant
from plantwise.store import ModelStore
from plantwise.workflows.boiler_house import BOILERS, boiler_house
from plantwise.workflows.demo import boiler_unit

TS = 0.2
SENSORS = {"FF": 0.01, "SD": 0.3, "header.p": 0.001, "boiler1.SF": 0.1, "boiler2.SF": 0.1, "boiler3.SF": 0.1}
MEASURED = ["header.p", "boiler1.SF", "boiler2.SF", "boiler3.SF"]


def _measured_model(plant: Plant) -> StateSpace:
    view = plant.copy()
    for name in list(view.outputs):
        view.remove_output(name)
    for k, name in enumerate(MEASURED):
        view.add_output(f"m{k}", name)
    return view.global_model(sparse=False)


def _steps(n, level, p, rng):
    flips = rng.random(n) < p
    return level * np.where(np.cumsum(flips) % 2 == 0, 1.0, -1.0)


def _record(rng, n=2000, truth=None, noise=True, bias_at=None):
    """Measured signals in SENSORS order from the (possibly faulty) true plant."""
    truth = _measured_model(boiler_house(Ts=TS)) if truth is None else truth
    u = np.column_stack([_steps(n, 1.0, 0.01, rng), _steps(n, 10.0, 0.006, rng)])
    s = np.column_stack([u, truth.simulate(u)])
    if bias_at is not None:
        s[bias_at:, 2] += 0.01
    if noise:
        s = s + rng.standard_normal(s.shape) * np.array(list(SENSORS.values()))
    return s


def _switched(rng, fault_plant, at, n):
    u = np.column_stack([_steps(n, 1.0, 0.01, rng), _steps(n, 10.0, 0.006, rng)])
    nominal, faulty = _measured_model(boiler_house(Ts=TS)), _measured_model(fault_plant)
    y1, x1 = nominal.simulate(u[:at], return_states=True)
    y2 = faulty.simulate(u[at:], x0=nominal.A @ x1[-1] + nominal.B @ u[at - 1])
    s = np.column_stack([u, np.vstack([y1, y2])])
    return s + rng.standard_normal(s.shape) * np.array(list(SENSORS.values()))


def _pipe_drop_plant():
    plant = boiler_house(Ts=TS)
    plant.replace_submodel("boiler3", boiler_unit(**dict(BOILERS["boiler3"], K=105.0)).discretize(TS))
    return plant


def _fuel_gain_plant():
    plant = boiler_house(Ts=TS)
    unit = boiler_unit(**BOILERS["boiler2"])
    unit = StateSpace(unit.A, np.asarray(unit.B) * [0.8, 1.0], unit.C, unit.D, Ts=None,
                      input_names=unit.input_names, output_names=unit.output_names)
    plant.replace_submodel("boiler2", unit.discretize(TS))
    return plant


# ------------------------------------------------------------ residual generators
def test_unit_residuals_are_white_with_the_predicted_variance_on_fault_free_data():
    rng = np.random.default_rng(1)
    gen = unit_residuals(boiler_house(Ts=TS), SENSORS)
    r, _ = gen.run(_record(rng, n=20000))
    r = r[100:]
    ratio = r.var(axis=0) / np.diag(gen.covariance)
    # Variance estimate of 20,000 samples: relative standard error about 1 %.
    assert np.all(np.abs(ratio - 1) < 0.06), ratio
    lag1 = [np.corrcoef(r[1:, j], r[:-1, j])[0, 1] for j in range(r.shape[1])]
    assert np.all(np.abs(lag1) < 0.05), lag1


def test_plant_innovations_are_white_with_the_predicted_covariance():
    rng = np.random.default_rng(2)
    gen = plant_innovations(boiler_house(Ts=TS), SENSORS)
    r, _ = gen.run(_record(rng, n=20000))
    r = r[200:]
    ratio = r.var(axis=0) / np.diag(gen.covariance)
    assert np.all(np.abs(ratio - 1) < 0.06), ratio
    lag1 = [np.corrcoef(r[1:, j], r[:-1, j])[0, 1] for j in range(r.shape[1])]
    assert np.all(np.abs(lag1) < 0.05), lag1


@pytest.mark.parametrize("small", [0, 3, 64])
def test_block_filter_gives_the_step_recursion_with_units_compiled_and_large_filters_time_parallel(small):
    # small=0: every filter time-parallel; 3: the units (at most 3 states) compiled, the
    # plant-wide Kalman filter time-parallel; 64: every filter compiled.
    plant = boiler_house(Ts=TS)
    units = unit_residuals(plant, SENSORS)
    gen = units.stack(plant_innovations(plant, SENSORS))
    bank = BlockFilter(gen, lag=8, block=300, small=small)
    assert (bank._large_states.size == gen.n_states) == (small == 0)
    assert (bank._large_states.size == 0) == (small == 64)
    s = _record(np.random.default_rng(4), n=1000)
    x0 = np.random.default_rng(5).standard_normal(gen.n_states)
    r, x_end = bank.run(s, x0)
    x, reference = x0.copy(), np.empty_like(r)
    for k in range(s.shape[0]):
        x, reference[k] = gen.step(x, s[k])
    np.testing.assert_allclose(r, reference, atol=1e-10, rtol=1e-10)
    np.testing.assert_allclose(x_end, x, atol=1e-10, rtol=1e-10)


def test_a_fault_inside_a_unit_reaches_only_that_units_residual():
    rng = np.random.default_rng(3)
    gen = unit_residuals(boiler_house(Ts=TS), SENSORS)
    truth = _measured_model(_fuel_gain_plant())
    r, _ = gen.run(_record(rng, n=3000, truth=truth, noise=False))
    scale = np.sqrt(np.diag(gen.covariance))
    peak = np.max(np.abs(r[50:]), axis=0) / scale
    names = list(gen.residuals)
    assert peak[names.index("boiler2:SF")] > 5
    for other in ("boiler1:SF", "boiler3:SF", "header:p"):
        assert peak[names.index(other)] < 1e-6


def test_unit_needing_an_unmeasured_signal_is_refused_when_requested():
    sensors = {k: v for k, v in SENSORS.items() if k != "header.p"}
    with pytest.raises(Exception, match="unmeasured"):
        unit_residuals(boiler_house(Ts=TS), sensors, units=["boiler1"])


# ------------------------------------------------------------ change tests
def _run_state(test, z, alpha):
    state = test.state(np.array([z.shape[1]]), np.zeros(z.shape[1], dtype=int))
    state.set_thresholds(alpha)
    out = [state.step(row) for row in z]
    return np.array([o[0] for o in out]), np.array([o[1] for o in out]), state.h


def test_chi_square_window_false_alarm_rate_matches_the_requested_rate():
    rng = np.random.default_rng(4)
    alpha, window, n = 0.01, 5, 200_000
    _, alarms, _ = _run_state(ChiSquareTest(window=window), rng.standard_normal((n, 2)), alpha)
    count = int(alarms.sum())
    # One test per window: alarms ~ Binomial(n / window, alpha * window).
    lo, hi = stats.binom.interval(0.999, n // window, alpha * window)
    assert lo <= count <= hi, (count, lo, hi)


def test_cusum_equals_a_direct_loop():
    rng = np.random.default_rng(5)
    z = rng.standard_normal((3000, 1)) + np.r_[np.zeros(1500), 0.7 * np.ones(1500)][:, None]
    stat, alarms, h = _run_state(CusumTest(shift=1.0), z, 1e-2)
    up = down = 0.0
    ref_stat, ref_alarm = [], []
    for x in z[:, 0]:
        up = max(0.0, up + x - 0.5)
        down = max(0.0, down - x - 0.5)
        g = max(up, down)
        ref_stat.append(g)
        ref_alarm.append(g > h[0])
        if g > h[0]:
            up = down = 0.0
    np.testing.assert_allclose(stat[:, 0], ref_stat, atol=1e-12)
    np.testing.assert_array_equal(alarms[:, 0], ref_alarm)
    assert np.sum(ref_alarm) > 10


def test_cusum_false_alarm_rate_is_close_to_the_requested_rate():
    rng = np.random.default_rng(6)
    alpha, n = 5e-3, 400_000
    _, alarms, _ = _run_state(CusumTest(shift=1.0), rng.standard_normal((n, 1)), alpha)
    observed = alarms.sum() / n
    # Siegmund's approximation is good to a few per cent; 2000 events give +-5 % (2 sigma).
    assert abs(observed / alpha - 1) < 0.15, observed


def test_cusum_threshold_gives_the_requested_mean_time_between_false_alarms():
    h = cusum_threshold(1.0, 1e-3)
    arl = (math.exp(h + 1.166) - h - 1.166 - 1) / 0.5
    assert arl == pytest.approx(1e3, rel=1e-6)


@pytest.mark.parametrize("kind", ["mean", "variance"])
def test_glr_equals_a_brute_force_loop(kind):
    rng = np.random.default_rng(7)
    window, m = 8, 2
    z = rng.standard_normal((400, m)) * np.r_[np.ones(200), 1.8 * np.ones(200)][:, None]
    test = GLRMeanTest(window=window) if kind == "mean" else GLRVarianceTest(window=window)
    stat, alarms, h = _run_state(test, z, 0.02)
    since, ref = [], []
    for row in z:
        since.append(row)
        recent = since[-window:]
        best = 0.0
        for n in range(1, len(recent) + 1):
            block = np.array(recent[-n:])
            if kind == "mean":
                best = max(best, n / 2 * float(np.sum(block.mean(axis=0) ** 2)))
            elif n >= 2:
                v = float(np.sum(block ** 2)) / (n * m)
                best = max(best, n * m / 2 * (v - 1 - math.log(v)))
        ref.append(best)
        if best > h[0]:
            since = []
    np.testing.assert_allclose(stat[:, 0], ref, rtol=1e-10, atol=1e-12)
    assert alarms.sum() > 0


@pytest.mark.parametrize("test", [GLRMeanTest(window=10), GLRVarianceTest(window=10)])
def test_glr_false_alarm_rate_is_close_to_the_requested_rate(test):
    rng = np.random.default_rng(8)
    alpha, n = 5e-3, 200_000
    _, alarms, _ = _run_state(test, rng.standard_normal((n, 1)), alpha)
    assert abs(alarms.sum() / n / alpha - 1) < 0.2


@pytest.mark.parametrize("rate", [0.0, 1.0, -0.1, 1.5, float("nan"), "often"])
def test_false_alarm_rate_outside_the_open_unit_interval_is_refused(rate):
    with pytest.raises(DataError, match="false_alarm_rate"):
        check_rate(rate)
    gen = unit_residuals(boiler_house(Ts=TS), SENSORS)
    with pytest.raises(DataError):
        Detector(gen, [CusumTest()], false_alarm_rate=rate)


# ------------------------------------------------------------ detector
def _detector(calibrate=True):
    plant = boiler_house(Ts=TS)
    units = unit_residuals(plant, SENSORS)
    gen = units.stack(plant_innovations(plant, SENSORS))
    det = Detector(gen, [CusumTest(1.0, groups=units.groups), ChiSquareTest(window=10, groups=("plant",)),
                         GLRVarianceTest(window=20, groups=units.groups)],
                   false_alarm_rate=1e-3, warmup=50, Ts=TS)
    if calibrate:
        det.calibrate(_record(np.random.default_rng(9), n=4000))
    return det


def _same_alarms(a, b):
    assert [(x.index, x.time, x.test, x.group, x.signal, x.threshold) for x in a] == \
        [(x.index, x.time, x.test, x.group, x.signal, x.threshold) for x in b]
    np.testing.assert_allclose([x.statistic for x in a], [x.statistic for x in b], rtol=1e-9, atol=1e-9)


def _same_diagnoses(a, b):
    # Scores equal in exact arithmetic may come out in either order; compare them by candidate.
    assert [(d.alarm_index, d.window, d.best, set(d.ties), d.signal, d.invalidated) for d in a] == \
        [(d.alarm_index, d.window, d.best, set(d.ties), d.signal, d.invalidated) for d in b]
    for x, y in zip(a, b):
        np.testing.assert_allclose([x.scores[c] for c in y.scores], list(y.scores.values()), atol=1e-9)
        np.testing.assert_allclose([x.evidence[c] for c in y.evidence], list(y.evidence.values()), atol=1e-8)


def test_online_updates_and_batch_run_agree_sample_by_sample():
    det = _detector()
    s = _switched(np.random.default_rng(10), _pipe_drop_plant(), 600, 1200)
    names = list(det.generator.signals)
    data = IOData(s[:, 2:], s[:, :2], Ts=TS, output_names=names[2:], input_names=names[:2])
    batch = det.run(data)
    det.reset()
    online = []
    for k in range(s.shape[0]):
        online += det.update(dict(zip(names, s[k])), time=k * TS)
        np.testing.assert_allclose(det._history[k % det._history.shape[0]], batch.residuals[k], atol=1e-10)
    _same_alarms(online, batch.alarms)
    _same_diagnoses(det.diagnoses, batch.diagnoses)
    assert len(batch.alarms) > 0 and batch.alarm_indices()[-1] >= 600


def _chain(units, rng, n, faults):
    """Signals of a chain of second-order units with sensor biases and gain faults injected."""
    unit = StateSpace([[0.9, 0.0], [0.05, 0.95]], [[0.1], [0.0]], [[0.0, 1.0]],
                      input_names=["inflow"], output_names=["level"])
    plant = Plant("chain", Ts=1.0)
    plant.add_input("feed")
    for i in range(units):
        plant.add_submodel(f"u{i}", unit)
        plant.connect(f"u{i}.inflow", "feed" if i == 0 else {"feed": 0.5, f"u{i - 1}.level": 0.5})
        plant.add_output(f"l{i}", f"u{i}.level")
    feed = _steps(n, 1.0, 0.02, rng)
    s = np.column_stack([feed, plant.global_model(sparse=True).simulate(feed[:, None])])
    for column, start, size in faults:
        s[start:, column] += size
    s += 0.01 * rng.standard_normal(s.shape)
    sensors = {"feed": 0.01, **{f"u{i}.level": 0.01 for i in range(units)}}
    return unit_residuals(plant, sensors), s


def _per_sample(det, s):
    det.reset()
    alarms = []
    for row in s:
        alarms += det.update(row)
    return alarms, list(det.diagnoses)


def test_block_run_gives_the_alarms_and_residuals_of_the_per_sample_loop_with_injected_faults():
    rng = np.random.default_rng(21)
    gen, s = _chain(30, rng, 3000, [(5, 900, 0.03), (17, 1500, -0.05), (29, 2200, 0.02)])
    s = s[:, [0] + [1 + int(n[1:].split(".")[0]) for n in gen.signals[1:]]]
    det = Detector(gen, [CusumTest(1.0), ChiSquareTest(window=10), GLRVarianceTest(window=12), GLRMeanTest(window=8)],
                   false_alarm_rate=1e-2, warmup=30, diagnosis_window=25, lookback=10)
    batch = det.run(s)
    reference, diagnoses = _per_sample(det, s)
    r, _ = det.generator.run(s)
    x = det.generator.initial_state()
    for k in range(s.shape[0]):
        x, rk = det.generator.step(x, s[k])
        np.testing.assert_allclose(r[k], rk, atol=1e-10)
    _same_alarms(batch.alarms, reference)
    _same_diagnoses(batch.diagnoses, diagnoses)
    faulty = {a.group for a in batch.alarms if a.index >= 900}
    assert {"u4", "u5", "u16", "u17", "u28", "u29"} & faulty
    assert len(batch.alarms) > 50


def test_blocks_of_any_size_interleave_with_single_sample_updates():
    rng = np.random.default_rng(22)
    gen, s = _chain(12, rng, 2500, [(3, 700, 0.04), (8, 1600, -0.04)])
    s = s[:, [0] + [1 + int(n[1:].split(".")[0]) for n in gen.signals[1:]]]
    det = Detector(gen, [CusumTest(1.0), ChiSquareTest(window=7), GLRVarianceTest(window=10)],
                   false_alarm_rate=1e-2, warmup=20, diagnosis_window=15)
    reference, diagnoses = _per_sample(det, s)
    det.reset()
    mixed, k = [], 0
    for size in [1, 3, 17, 200, 1, 1, 64, 999, 5, 1209]:
        block = s[k:k + size]
        if size == 1:
            mixed += det.update(block[0])
        else:
            mixed += det.update_block(block)
        k += size
    assert k == s.shape[0]
    _same_alarms(mixed, reference)
    _same_diagnoses(det.diagnoses, diagnoses)


@pytest.mark.parametrize("test", [CusumTest(1.0), ChiSquareTest(window=7), GLRVarianceTest(window=8),
                                  GLRMeanTest(window=6)])
def test_a_change_test_on_blocks_leaves_the_state_and_statistics_of_its_steps(test):
    rng = np.random.default_rng(23)
    dims = np.array([1, 2, 1])
    z = rng.standard_normal((3000, 4))
    z[1500:, 1] += 1.0
    z[2000:, 3] *= 2.0
    stepped, blocked = (test.state(dims, np.repeat(np.arange(3), dims)) for _ in range(2))
    stepped.set_thresholds(1e-2)
    blocked.set_thresholds(1e-2)
    out = [stepped.step(row) for row in z]
    ref_stat, ref_alarm = np.array([o[0] for o in out]), np.array([o[1] for o in out])
    samples, which, stats, pos = [], [], [], 0
    for size in [1, 5, 700, 13, 1000, 1281]:
        k, i, _, st = blocked.block(np.ascontiguousarray(z[pos:pos + size].T), statistics=True)
        samples += list(k + pos)
        which += list(i)
        stats.append(st)
        pos += size
    rows, cols = np.nonzero(ref_alarm)
    np.testing.assert_array_equal(samples, rows)
    np.testing.assert_array_equal(which, cols)
    np.testing.assert_allclose(np.hstack(stats).T, ref_stat, atol=1e-8, rtol=1e-9)
    assert rows.size > 20


def test_calibration_needs_samples_for_the_largest_group_only_and_whitens_each_group():
    det = _detector(calibrate=False)
    gen = det.generator
    largest = int(np.bincount(gen.group_index).max())
    assert largest < gen.n_residuals  # so the requirement below is the per-group one
    n = det.warmup + 10 * largest + 10
    with pytest.raises(InsufficientDataError, match=f"at least {10 * largest + 10} samples"):
        det.calibrate(_record(np.random.default_rng(3), n=n - 1))
    record = _record(np.random.default_rng(3), n=n)
    det.calibrate(record)
    # the calibration record's own whitened residuals: zero mean and, per group, the identity
    # sample covariance (np.cov of each block, the dense estimate the old code formed)
    z = det.run(record, statistics=False).residuals[det.warmup:]
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-9)
    for g in range(len(gen.groups)):
        cols = np.flatnonzero(gen.group_index == g)
        np.testing.assert_allclose(np.cov(z[:, cols], rowvar=False).reshape(cols.size, cols.size), np.eye(cols.size),
                                   atol=1e-9)


def test_missing_channel_in_a_sample_is_refused():
    det = _detector(calibrate=False)
    sample = dict(zip(det.generator.signals, np.zeros(6)))
    sample["boiler2.SF"] = float("nan")
    with pytest.raises(DataError, match="boiler2.SF"):
        det.update(sample)
    del sample["boiler2.SF"]
    with pytest.raises(DataError, match="boiler2.SF"):
        det.update(sample)


def test_out_of_order_timestamps_are_refused():
    det = _detector(calibrate=False)
    sample = np.zeros(6)
    det.update(sample, time=1.0)
    with pytest.raises(DataError, match="order"):
        det.update(sample, time=0.8)
    with pytest.raises(DataError, match="order"):
        det.update(sample, time=1.0)
    with pytest.raises(DataError, match="order"):
        det.run(np.zeros((5, 6)), time=[0.0, 0.2, 0.1, 0.3, 0.4])


def test_false_alarm_rate_of_the_calibrated_detector_is_near_the_requested_rate():
    det = _detector()
    rng = np.random.default_rng(11)
    alarms, samples = 0, 0
    for _ in range(6):
        result = det.run(_record(rng, n=5000))
        alarms += int(np.sum(result.alarm_indices() >= 50))
        samples += 5000 - 50
    # About 30 expected; a factor 2 either way is far outside Poisson scatter (p < 1e-3).
    assert 0.5 < alarms / samples / 1e-3 < 2.0, alarms


@pytest.mark.parametrize(
    "make, truth",
    [("pipe", "unit:boiler3"), ("fuel", "unit:boiler2"), ("bias", "sensor:header.p")],
)
def test_faults_are_isolated_to_their_unit_or_sensor(make, truth):
    det = _detector()
    rng = np.random.default_rng(12)
    if make == "bias":
        s = _record(rng, n=1200, bias_at=600)
    else:
        s = _switched(rng, _pipe_drop_plant() if make == "pipe" else _fuel_gain_plant(), 600, 1200)
    result = det.run(s)
    diag = next(d for d in result.diagnoses if d.alarm_index >= 600)
    assert diag.best == truth, diag.scores
    if truth.startswith("unit:"):
        assert diag.invalidated == (truth.split(":")[1],)
    else:
        assert diag.invalidated == ()


def test_flagging_a_suspect_model_keeps_the_model_and_the_active_version(tmp_path):
    with ModelStore(tmp_path / "m.db") as store:
        model = boiler_house(Ts=TS)["boiler3"].model
        store.put("boiler3", model, note="step test")
        store.tag_active("boiler3", 1)
        assert not is_suspect(store, "boiler3")
        version = flag_suspect(store, "boiler3", "residual inconsistent with its model at t=120 s")
        assert version == 2 and is_suspect(store, "boiler3")
        assert store.active("boiler3") == 1
        np.testing.assert_array_equal(store.get("boiler3", 2).A, model.A)


def test_batch_run_leaves_the_callers_array_untouched_and_names_missing_channels():
    det = _detector(calibrate=False)
    s = _record(np.random.default_rng(13), n=200)
    before = s.copy()
    det.run(s)
    np.testing.assert_array_equal(s, before)
    names = list(det.generator.signals)
    data = IOData(s[:, 3:], s[:, :2], Ts=TS, output_names=names[3:], input_names=names[:2])
    with pytest.raises(DataError, match="header.p"):
        det.run(data)


def test_calibration_on_several_records_pools_their_residuals_each_from_a_fresh_start():
    rng = np.random.default_rng(7)
    records = [_record(rng, n=n) for n in (900, 1300)]
    pooled = _detector(calibrate=False).calibrate(records)
    # the whitened residuals of both records, each run from a fresh filter state, are zero mean together
    z = [pooled.run(r, statistics=False).residuals[pooled.warmup:] for r in records]
    np.testing.assert_allclose(np.vstack(z).mean(axis=0), 0.0, atol=1e-9)
    joined = _detector(calibrate=False).calibrate(np.vstack(records))  # one record across the seam: not the same
    assert not np.allclose(np.vstack([joined.run(r, statistics=False).residuals[joined.warmup:] for r in records]
                                     ).mean(axis=0), 0.0, atol=1e-9)
