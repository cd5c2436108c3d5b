"""Damaged, edited and hostile model files: one clear QuadfddError each, never a traceback or a wrong model."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest

from quadfdd.core import persist
from quadfdd.core.errors import QuadfddError
from quadfdd.fdd.run_window import RunWindow
from quadfdd.monitoring import PCAMonitor
from quadfdd.plant.experiment import make_dataset
from quadfdd.runs.pipeline import DoubleGranularityFDD


@pytest.fixture(scope="module")
def train():
    return make_dataset(4, [], 0, samples=600, seed=1, log_rate=500)


@pytest.fixture(scope="module")
def model_path(train, tmp_path_factory):
    return DoubleGranularityFDD(window=RunWindow(decimate=10)).fit(train).save(tmp_path_factory.mktemp("m") / "model.zip")


def members(path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def write(path, meta: dict | bytes, arrays: dict | bytes, compression=zipfile.ZIP_DEFLATED):
    if isinstance(arrays, dict):
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        arrays = buffer.getvalue()
    with zipfile.ZipFile(path, "w", compression=compression) as zf:
        zf.writestr("meta.json", meta if isinstance(meta, bytes) else json.dumps(meta))
        zf.writestr("arrays.npz", arrays)
    return path


def parts(path):
    m = members(path)
    with np.load(io.BytesIO(m["arrays.npz"])) as npz:
        arrays = {k: npz[k] for k in npz.files}
    return json.loads(m["meta.json"]), arrays


def edited(meta, arrays, edit):
    meta, arrays = json.loads(json.dumps(meta)), {k: v.copy() for k, v in arrays.items()}
    edit(meta, arrays)
    return meta, arrays


def set_array(key, value):
    return lambda meta, arrays: arrays.__setitem__(key, value)


def scaled(key, factor):
    return lambda meta, arrays: arrays.__setitem__(key, arrays[key] * factor)


def entry(key, value):
    def edit(meta, arrays):
        *head, last = key.split(".")
        node = meta
        for k in head:
            node = node[k]
        node[last] = value
    return edit


def deleted(key):
    def edit(meta, arrays):
        if key in arrays:
            del arrays[key]
            return
        *head, last = key.split(".")
        node = meta
        for k in head:
            node = node[k]
        del node[last]
    return edit


NAN = float("nan")
EDITS = {
    "nan mean": lambda meta, arrays: arrays["monitors/detection/mean"].__setitem__(0, NAN),
    "inf component": lambda meta, arrays: arrays["monitors/detection/components"].__setitem__((0, 0), np.inf),
    "zero eigenvalues": scaled("monitors/detection/eigenvalues", 0.0),
    "scaled eigenvalues": scaled("monitors/detection/eigenvalues", 2.0),
    "unsorted eigenvalues": lambda meta, arrays: arrays.__setitem__(
        "monitors/detection/eigenvalues", arrays["monitors/detection/eigenvalues"][::-1].copy()),
    "non-orthonormal loadings": scaled("monitors/detection/components", 1.5),
    "zero scale": scaled("monitors/detection/scale", 0.0),
    "wrong shape": set_array("monitors/detection/mean", np.zeros(2)),
    "string array": set_array("monitors/detection/mean", np.array(["a"] * 7)),
    "missing array": deleted("monitors/detection/components"),
    "missing motor model": deleted("secondary/motor_model/coef"),
    "unstable motor model": scaled("secondary/motor_model/coef", 5.0),
    "negative t2 limit": entry("monitors.detection.t2_limit", -1.0),
    "nan spe limit": entry("monitors.detection.spe_limit", NAN),
    "zero spe limit": entry("monitors.detection.spe_limit", 0.0),
    "string limit": entry("monitors.detection.t2_limit", "high"),
    "negative persistence": entry("options.alarm.persistence", -3),
    "nan persistence": entry("options.alarm.persistence", NAN),
    "unknown part parameter": entry("options.namer.colour", "red"),
    "part not a dict": entry("options.calibrator", 0.01),
    "bad budget": entry("options.calibrator.false_alarm_rate", 2.0),
    "fractional components": entry("monitors.detection.n_components", 2.5),
    "too many components": entry("monitors.detection.n_components", 99),
    "few samples": entry("monitors.detection.n_samples_fit", 3),
    "monitors list": entry("monitors", []),
    "no detection": deleted("monitors.detection"),
    "variable the data lack": entry("variables.detection", ["psi", "theta", "phi", "V1", "V2", "V3", "nope"]),
    "monitor names edited": entry("monitors.detection.feature_names", ["a", "b", "c", "d", "e", "f", "g"]),
    "nan vehicle constant": entry("params.airframe.mass", NAN),
    "no params": deleted("params"),
    "options not a dict": entry("options", "x"),
    "unknown option": entry("options.colour", "red"),
    "nan motor dt": entry("secondary.motor_model_dt", NAN),
    "n_train_runs text": entry("n_train_runs", "many"),
    # values fit never leaves: each would have given a verdict without a word
    "calibration deleted": deleted("calibration"),
    "calibration scale as bool": entry("calibration.scale", True),
    "calibration scale 1e-320": entry("calibration.scale", 1e-320),
    "calibration status edited": entry("calibration.status", "great"),
    "decimate edited": entry("decimate", 3),
    "window decimate edited": entry("options.window.decimate", 3),
    "motor model all zero": scaled("secondary/motor_model/coef", 0.0),
    "complex mean": lambda meta, arrays: arrays.__setitem__(
        "monitors/detection/mean", arrays["monitors/detection/mean"] + 1e-3j),
    "complex components": lambda meta, arrays: arrays.__setitem__(
        "monitors/detection/components", arrays["monitors/detection/components"].astype(complex)),
    "persistence 1e9": entry("options.alarm.persistence", 10**9),
}


@pytest.mark.parametrize("name", sorted(EDITS))
def test_edited_values_are_refused(model_path, tmp_path, name):
    meta, arrays = edited(*parts(model_path), EDITS[name])
    path = write(tmp_path / "edited.zip", json.dumps(meta, allow_nan=True).encode(), arrays)
    with pytest.raises(QuadfddError) as info:
        DoubleGranularityFDD.load(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_the_unedited_model_loads(model_path, tmp_path):
    path = write(tmp_path / "same.zip", *parts(model_path))
    assert DoubleGranularityFDD.load(path).variables_ == DoubleGranularityFDD.load(model_path).variables_


def test_deep_nesting_and_unsupported_compression_are_refused(model_path, tmp_path):
    meta, arrays = parts(model_path)
    deep = json.dumps(meta)[:-1] + ', "x": ' + "[" * 100000 + "]" * 100000 + "}"
    with pytest.raises(QuadfddError, match="nested too deeply"):
        DoubleGranularityFDD.load(write(tmp_path / "deep.zip", deep.encode(), arrays))
    path = write(tmp_path / "bz.zip", meta, arrays, compression=zipfile.ZIP_BZIP2)
    raw = bytearray(path.read_bytes())
    # mark both members as compressed with method 99 (AE-x), which zipfile cannot read
    for sig in (b"PK\x03\x04", b"PK\x01\x02"):
        start = 0
        while (at := raw.find(sig, start)) >= 0:
            offset = at + (8 if sig == b"PK\x03\x04" else 10)
            raw[offset:offset + 2] = (99).to_bytes(2, "little")
            start = at + 4
    path.write_bytes(bytes(raw))
    with pytest.raises(QuadfddError, match="unsupported compression"):
        DoubleGranularityFDD.load(path)


def test_decompression_bombs_are_refused_from_the_directory(model_path, tmp_path, monkeypatch):
    meta, arrays = parts(model_path)
    bomb = tmp_path / "bomb.zip"
    with zipfile.ZipFile(bomb, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("meta.json", json.dumps(meta))
        with zf.open("arrays.npz", "w", force_zip64=True) as member:
            block = bytes(1 << 20)
            for _ in range(300):  # 300 MB of zeros: a few hundred KB compressed
                member.write(block)
    assert bomb.stat().st_size < 2 << 20
    with pytest.raises(QuadfddError, match="declares .* bytes uncompressed"):
        DoubleGranularityFDD.load(bomb)
    # an npz member whose header claims a huge shape over a few bytes of data
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (1 << 40,)})
    npz = io.BytesIO()
    with zipfile.ZipFile(npz, "w") as zf:
        zf.writestr("monitors/detection/mean.npy", header.getvalue() + bytes(64))
    with pytest.raises(QuadfddError, match="declares shape"):
        DoubleGranularityFDD.load(write(tmp_path / "shape.zip", meta, npz.getvalue()))
    # a directory that under-states a member's size cannot inflate it past the bound
    monkeypatch.setattr(persist, "MAX_META_BYTES", 100)
    with pytest.raises(QuadfddError, match="declares"):
        DoubleGranularityFDD.load(model_path)


def test_pca_monitor_from_bundle_checks_invariants(train):
    monitor = PCAMonitor(n_components=2).fit(train[["psi", "theta", "phi", "V1", "V2", "V3", "V4"]])
    meta, arrays = monitor.to_bundle()
    assert PCAMonitor.from_bundle(meta, arrays).t2_limit_ == monitor.t2_limit_
    for key, value in [("mean", np.full(7, np.nan)), ("eigenvalues", np.zeros(7)),
                       ("components", np.ones((2, 7)))]:
        with pytest.raises(QuadfddError, match="corrupt PCA monitor data"):
            PCAMonitor.from_bundle(meta, {**arrays, key: value})
    with pytest.raises(QuadfddError, match="spe_limit"):
        PCAMonitor.from_bundle({**meta, "spe_limit": -1.0}, arrays)


FLIGHT_EDITS = {
    "envelope margin 1e300": entry("envelope.margin", 1e300),
    "envelope margin 1": entry("envelope.margin", 1.0),
    "nan heading tau": entry("options.heading_tau", NAN),
    "negative heading tau": entry("options.heading_tau", -1.0),
    "zero rate": entry("rate_hz", 0.0),
    "unknown angle input": entry("angles_used.psi", "sideways"),
    "nan segment threshold": lambda meta, arrays: meta["options"].__setitem__(
        "segment", {**(meta["options"]["segment"] or {}), "min_throttle": NAN}),
    "nan pipeline mean": lambda meta, arrays: arrays["pipeline/monitors/detection/mean"].__setitem__(0, NAN),
    "nan pipeline persistence": entry("pipeline.options.alarm.persistence", NAN),
    "pipeline calibration deleted": deleted("pipeline.calibration"),
    "pipeline scale 1e-320": entry("pipeline.calibration.scale", 1e-320),
    "pipeline motor scale below 1": entry("pipeline.calibration.motor_scale", 0.5),
    "pipeline decimate edited": entry("pipeline.decimate", 4),
    "pipeline persistence 1e9": entry("pipeline.options.alarm.persistence", 10**9),
    # finite but absurd windows (s): an array of 1e300 samples was asked for when the log was scored
    "explain window 1e300 s": entry("pipeline.options.namer.explain_s", 1e300),
    "effectiveness window 1e300 s": entry("pipeline.secondary.effectiveness.window_s", 1e300),
    "effectiveness acceleration window 1e300 s": entry("pipeline.secondary.effectiveness.accel_window_s", 1e300),
}


@pytest.fixture(scope="module")
def flight_model(tmp_path_factory):
    pytest.importorskip("pyulog")
    import flight_sim as fs
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    folder = tmp_path_factory.mktemp("flight")
    log = read_log(fs.write_hover_ulog(folder / "healthy.ulg", 12, duration=20))
    return FlightFDD().fit([log]).save(folder / "flight.zip")


@pytest.mark.parametrize("name", sorted(FLIGHT_EDITS))
def test_edited_flight_models_are_refused(flight_model, tmp_path, name):
    from quadfdd.flight.model import FlightFDD

    assert FlightFDD.load(write(tmp_path / "same.zip", *parts(flight_model))).rate_hz_ > 0
    meta, arrays = edited(*parts(flight_model), FLIGHT_EDITS[name])
    with pytest.raises(QuadfddError) as info:
        FlightFDD.load(write(tmp_path / "edited.zip", json.dumps(meta, allow_nan=True).encode(), arrays))
    # one line, and the remedy is the flight model's (a damaged pipeline inside it is not refitted by 'quadfdd fit')
    assert "\n" not in str(info.value) and "'quadfdd log --train" in str(info.value), str(info.value)


CALIBRATED_EDITS = {
    # a scored log asked for an array of 1e300 samples ('unexpected ValueError'), or squared the spread into an
    # OverflowError: the calibration record is checked on load
    "slow window 1e300 s": entry("pipeline.calibration.slow_s", 1e300),
    "motor window 1e300 s": entry("pipeline.calibration.motors.1.window_s", 1e300),
    "motor within-flight spread 1e300": entry("pipeline.calibration.motors.2.within_sd", 1e300),
    "motor between-flight spread -1": entry("pipeline.calibration.motors.3.between_sd", -1.0),
    "motor record not a record": entry("pipeline.calibration.motors.4", 7),
    # finite but no calibration writes them: every sample over a limit of -1 named motor 1 ('fault 1')
    "motor limit -1": entry("pipeline.calibration.motors.1.limit", -1.0),
    "motor mean over its limit": entry("pipeline.calibration.motors.2.mean", 0.9),
}


@pytest.fixture(scope="module")
def calibrated_flight_model(tmp_path_factory):
    pytest.importorskip("pyulog")
    import flight_sim as fs
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    folder = tmp_path_factory.mktemp("calibrated")
    model = FlightFDD().fit([read_log(fs.write_hover_ulog(folder / "healthy.ulg", 12, duration=45))])
    assert model.to_bundle()[0]["pipeline"]["calibration"]["motors"]  # long enough to calibrate the motor rule
    return model.save(folder / "flight.zip")


@pytest.mark.parametrize("name", sorted(CALIBRATED_EDITS))
def test_edited_flight_calibrations_are_refused(calibrated_flight_model, tmp_path, name):
    from quadfdd.flight.model import FlightFDD

    assert FlightFDD.load(write(tmp_path / "same.zip", *parts(calibrated_flight_model))).rate_hz_ > 0
    meta, arrays = edited(*parts(calibrated_flight_model), CALIBRATED_EDITS[name])
    with pytest.raises(QuadfddError, match="calibration") as info:
        FlightFDD.load(write(tmp_path / "edited.zip", json.dumps(meta, allow_nan=True).encode(), arrays))
    assert "\n" not in str(info.value) and "'quadfdd log --train" in str(info.value), str(info.value)
