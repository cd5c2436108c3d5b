"""The held-out test of the motor-lag terms (`quadfdd.model.hybrid.lag_test`): kept on the simulated stand,
whose motors lag (τ_m = 0.05 s, recovered from the kept terms), dropped on data whose rotors follow their
voltages, left out untested when nothing measures them."""

from __future__ import annotations

import numpy as np
import pytest

from quadfdd.core import schema
from quadfdd.model.hybrid.hybrid_model import HybridModel
from quadfdd.model.hybrid.lag_test import LAG_MIN_GAIN, keeps
from quadfdd.model.hybrid.terms import hover_terms, lag_terms
from quadfdd.plant.experiment import make_dataset
from quadfdd.vehicle.params import HoverParams

PARAMS = HoverParams()
#: every term's method given, so that no sweep is needed (the selector picks these on the stand)
METHODS = {t.name: t.paper_method for t in hover_terms()} | {t.name: "SSI" for t in lag_terms()}


@pytest.fixture(scope="module")
def train():
    return make_dataset(6, [], 0, samples=501, seed=10, log_rate=500.0)


@pytest.fixture(scope="module")
def model(train):
    return HybridModel(sweep=None, methods=METHODS).fit(train)


def lag_free(frame):
    """The same runs with rotors that follow their voltages at once: Omega = k_omega V (measured with noise)."""
    out = frame.copy()
    rng = np.random.default_rng(0)
    for w, v in zip(schema.rotor_speeds(), schema.voltages()):
        out[w + "_true"] = PARAMS.k_omega * out[v + "_true"]
        out[w] = out[w + "_true"] + 2.0 * rng.standard_normal(len(out))
    return out


def test_lag_terms_kept_where_the_motors_lag(model):
    assert [t.name for t in model.terms_][-3:] == [t.name for t in lag_terms()]
    for name, report in model.lag_test_.items():
        assert report["kept"] and len(report["gains"]) == 2 and min(report["gains"]) > 0.9, (name, report)
    # each kept term is a first-order SSI whose pole is the motor's: tau = -dt / ln(pole)
    for t in lag_terms():
        lin = model.linearizers_[t.name]
        assert lin.order_ == 1
        tau = -model.dt_ / np.log(np.abs(lin.eigenvalues_[0]))
        assert tau == pytest.approx(PARAMS.tau_m, rel=0.02)


def test_lag_terms_dropped_where_the_rotors_follow_the_voltages(train):
    m = HybridModel(sweep=None, methods=METHODS).fit(lag_free(train))
    assert [t.name for t in m.terms_] == [t.name for t in hover_terms()]
    for report in m.lag_test_.values():
        assert not report["kept"] and max(report["gains"]) < LAG_MIN_GAIN and "not lowered" in report["reason"]
    assert sorted(m.selection_) == sorted(t.name for t in hover_terms())


def test_auto_without_a_measure_leaves_the_lag_terms_out(train):
    m = HybridModel(sweep=None, methods={t.name: t.paper_method for t in hover_terms()}).fit(train)
    assert len(m.terms_) == 6
    assert all(not r["kept"] and "not tested" in r["reason"] for r in m.lag_test_.values())
    paper = {t.name: t.paper_method for t in hover_terms()}
    assert HybridModel(sweep=None, methods=paper, lag_terms=False).fit(train).lag_test_ == {}
    forced = HybridModel(sweep=None, methods=METHODS, lag_terms=True).fit(lag_free(train))
    assert len(forced.terms_) == 9 and all(r["kept"] for r in forced.lag_test_.values())


def test_the_rule_needs_every_fold():
    assert keeps([0.5, 0.2]) and not keeps([0.5, 0.05]) and not keeps([])


def test_kept_terms_survive_save_and_load(model, train, tmp_path):
    back = HybridModel.load(model.save(tmp_path / "hybrid.zip"))
    assert [t.name for t in back.terms_] == [t.name for t in model.terms_]
    assert back.lag_test_ == model.lag_test_
    np.testing.assert_allclose(back.predict_accelerations(train).to_numpy(),
                               model.predict_accelerations(train).to_numpy(), rtol=1e-12, atol=1e-15)
