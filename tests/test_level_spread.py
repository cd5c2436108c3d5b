"""What sets the spread of the level test (`benchmarks/flight_level_spread.py`): its pooled alternative's
arithmetic, and the model-free reason the 10 mm cut's motor 4 is not named (its share of the commands lies
inside the healthy flights' spread)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from tests.shared_data import DATA, shared_log

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
CUT = "ardupilot_cutprop"
needs_cut = pytest.mark.skipif(not (DATA / CUT).is_dir(), reason="needs ../shared/data/ardupilot_cutprop")


def _entry(means, within):
    tau = float(np.std(means, ddof=1)) if len(means) > 1 else 0.0
    return {"mean": float(np.mean(means)), "within_sd": within, "between_sd": max(tau, within),
            "n_flights": len(means), "window_s": 5.0, "within_df": 20, "share_per_minute": 0.001,
            "flight_means": {str(i): m for i, m in enumerate(means)}}


def test_tau_pooled_over_the_motors_is_the_root_mean_square_of_theirs_with_three_dof_a_flight(monkeypatch):
    import flight_level_spread as ls
    import quadfdd.fdd.motor_evidence as me

    monkeypatch.setattr(me, "LEVEL_PRIOR_DF", 8.0)
    cal = {1: _entry([0.01, 0.03, 0.02], 0.001), 2: _entry([0.02, 0.02, 0.02], 0.001),
           3: _entry([0.0, 0.01, 0.02], 0.001), 4: _entry([0.01, 0.07, 0.04], 0.05)}
    out, prior = ls.pooled(cal)
    tau = np.sqrt(np.mean([0.01 ** 2, 0.0, 0.01 ** 2, 0.03 ** 2]))
    assert out[1]["between_sd"] == pytest.approx(tau) and out[2]["between_sd"] == pytest.approx(tau)
    assert out[4]["between_sd"] == 0.05                       # its own floor kept: two flights differ at least that
    assert prior + 3 - 1 == pytest.approx(8.0 + 3 * (3 - 1))  # level_spread adds N - 1: the four count 3(N - 1)
    both, _ = ls.pooled(cal, floor_too=True)
    w = np.sqrt(np.mean([0.001 ** 2] * 3 + [0.05 ** 2]))
    assert both[1]["within_sd"] == pytest.approx(w) and both[1]["within_df"] == 80
    single, prior1 = ls.pooled({c: _entry([0.02], 0.01) for c in (1, 2, 3, 4)})
    assert single[1]["between_sd"] == 0.01 and prior1 == 8.0  # one flight: no τ to pool


@needs_cut
def test_the_10mm_cuts_motor_4_share_lies_inside_what_four_healthy_flights_allow_at_the_level_quantile():
    from flight_baselines import commands, segment_rows
    from quadfdd.flight.baseline_rules import middle_rows, trim_ratios

    def share(name):
        rows = segment_rows(shared_log(f"{CUT}/{name}"))
        t, u = rows["t"].to_numpy(), commands(rows)
        return trim_ratios(u[middle_rows(t)])

    healthy = np.array([share(f"{m}_good_prop_{i}.BIN") for m in ("hover", "straight") for i in (1, 2)])
    cut = share("hover_10mm_cut_1.BIN")
    assert int(np.argmax(cut)) == 3                                 # motor 4 carries the cut's trim evidence
    assert cut[3] > healthy[:, 3].max()                             # over every healthy flight's ...
    z = (cut[3] - healthy[:, 3].mean()) / healthy[:, 3].std(ddof=1)
    # ... but inside their flight-to-flight spread at the level test's quantile under the model of all four
    # (t 3.9, README tables:level_spread) with the training mean's own uncertainty over four flights
    assert 1.5 < z < 3.9 * np.sqrt(1.0 + 1.0 / 4)
    sd = healthy.std(axis=0, ddof=1)
    assert int(np.argmax(sd)) == 3                                  # motor 4 varies most from flight to flight
