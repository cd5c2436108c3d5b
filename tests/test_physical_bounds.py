"""Absurd values are refused or set aside against physical bounds (`quadfdd.core.schema.PHYSICAL_BOUNDS`), and no
numpy overflow warning reaches the user: a dataset with Vc1 = 1e200 for a whole run or theta = 1e308 at
one row is refused in one line naming the column and the row; a shared flight log whose gyro reads 1e30
deg/s at one sample and whose battery reads 3e38 V (a float32's largest) at another is read with those
samples set aside and bridged as missing ones, with a note, and scored without a warning."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dataflash_edit import DataFlashLog
from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from shared_data import DATA

CUT = DATA / "ardupilot_cutprop"


@pytest.fixture(scope="module")
def dataset():
    from quadfdd.plant.experiment import make_dataset

    return make_dataset(3, [], 0, samples=300, seed=0)


@pytest.mark.parametrize("column, row, value", [("Vc1", None, 1e200), ("theta", 17, 1e308), ("Omega2", 5, -1e300)])
def test_a_dataset_with_absurd_values_is_refused_in_one_line(dataset, column, row, value):
    from quadfdd.runs.pipeline import DoubleGranularityFDD

    frame = dataset.copy()
    if row is None:
        frame.loc[frame[schema.RUN] == frame[schema.RUN].iloc[0], column] = value
    else:
        frame.loc[row, column] = value
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(QuadfddError) as info:
            DoubleGranularityFDD().fit(frame)
    text = str(info.value)
    assert text.startswith(f"the column {column} holds {value:.6g} at row {0 if row is None else row}")
    assert "beyond any physical" in text and "\n" not in text


def test_the_bounds_leave_every_simulated_and_shared_value_alone(dataset):
    from quadfdd.data.dataset import check_physical

    check_physical(dataset, list(dataset.columns))  # the simulator's own data, faults included below
    from quadfdd.plant.experiment import make_dataset

    faulty = make_dataset(0, ["A", "B", "rotor:2"], 2, samples=300, seed=1)
    check_physical(faulty, list(faulty.columns))


@pytest.mark.skipif(not (CUT / "hover_good_prop_2.BIN").is_file(), reason="../shared/data is absent")
def test_absurd_samples_in_a_log_are_set_aside_and_scored_without_a_warning(tmp_path):
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    log = DataFlashLog((CUT / "hover_good_prop_2.BIN").read_bytes())
    rate_at = log.values("RATE")[300]["TimeUS"]
    bat_at = log.values("BAT")[100]["TimeUS"]
    log.edit("RATE", lambda m: {**m, "R": 1e30} if m["TimeUS"] == rate_at else m)
    log.edit("BAT", lambda m: {**m, "Volt": 3e38} if m["TimeUS"] == bat_at else m)  # float32's largest
    path = tmp_path / "absurd.BIN"
    path.write_bytes(log.to_bytes())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read = read_log(path)
        model = FlightFDD().fit([read_log(CUT / "hover_good_prop_1.BIN")])
        score = model.diagnose(read)
    assert any(n.startswith("RATE: values beyond any physical one set aside") and "1 of p" in n
               for n in read.meta["notes"])
    assert any(n.startswith("BAT: values beyond any physical one set aside") for n in read.meta["notes"])
    assert np.isfinite(read.frame[schema.BODY_RATES + [schema.BATTERY_V]].to_numpy()).all()
    assert np.abs(read.frame["p"]).max() < 10.0 and read.frame[schema.BATTERY_V].max() < 20.0
    assert score.status == "no fault"
