"""The flight's verdict from what the scorer found: a loss of control, the alarm episodes, the counts of
samples (too few, outside the envelope, repaired) and the calibration of the budget."""

from __future__ import annotations

import math

import numpy as np

from quadfdd.flight.scoring.explain import SATURATION_WINDOW_S
from quadfdd.flight.scoring.plausibility import SENSOR
from quadfdd.flight.scoring.verdict import Counts, Episode, LossOfControl, Verdict

#: loss of control: a pitch or roll attitude error beyond this (deg) ...
LOSS_OF_CONTROL_DEG = 30.0
#: ... held this long (s): the field's convention of a trigger time (PX4's failure detector: FD_FAIL_R_TTRI,
#: FD_FAIL_P_TTRI, 0.3 s), so that one damaged sample or a setpoint step the vehicle follows is no loss of control
LOSS_OF_CONTROL_HOLD_S = 0.3
#: the verdict is inconclusive when more than this share of the airborne samples lies outside the envelope
MAX_OUTSIDE_SHARE = 0.5
#: ... or more than this share of them was repaired by the log reader
MAX_REPAIRED_SHARE = 0.5
#: at one start time the fast rule (the fault's first effect) leads, then the others
RULE_ORDER = {"loss of control": 0, "plausibility": 1, "fast": 2, "motor": 3, "slow": 4}


def beyond_control(angles) -> np.ndarray:
    """Per sample: is the pitch or roll error (the monitored angles psi, theta, phi, rad) beyond the limit."""
    return np.abs(np.asarray(angles, dtype=float)[:, 1:]).max(axis=1) > math.radians(LOSS_OF_CONTROL_DEG)


class LostControl:
    """Per sample of one segment, fed in time order over calls: has the pitch or roll error been beyond
    `LOSS_OF_CONTROL_DEG` on every sample for `LOSS_OF_CONTROL_HOLD_S` (the run carried across calls). The
    compiled core (`quadfdd.flight.scoring.loops.sample_segment.segment_rows`) holds the same run."""

    def __init__(self):
        self.start = math.nan  # the time the current run beyond the limit began

    def update(self, t, angles) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        beyond = beyond_control(angles)
        n = t.size
        if n == 0:
            return beyond
        idx = np.arange(n)
        prev = np.concatenate([[self.start == self.start], beyond[:-1]])
        begin = np.maximum.accumulate(np.where(beyond & ~prev, idx, -1))  # the run's first sample in this call
        start = np.where(begin >= 0, t[np.maximum(begin, 0)], self.start)
        self.start = float(start[-1]) if beyond[-1] else math.nan
        return beyond & (t - start >= LOSS_OF_CONTROL_HOLD_S - 1e-9)


def loss_of_control(t: float, angles, pinned: dict, motor_names) -> tuple[LossOfControl, Episode]:
    """The loss of control at `t` (angles psi, theta, phi in rad; `pinned`: motor -> seconds at its maximum
    before it) and its episode, explained: the channel that left, the motor pinned longest."""
    deg = np.degrees(np.abs(np.asarray(angles, dtype=float)))
    channel = "pitch" if deg[1] >= deg[2] else "roll"
    motors = sorted(pinned, key=lambda j: -pinned[j])[:1] if pinned else []
    lost = LossOfControl(t=t, channel=channel, error_deg=[float(d) for d in deg], pinned=pinned, components=motors,
                         component_names=[f"{motor_names[j - 1]} motor ({j})" for j in motors])
    worst = max(deg[1], deg[2])
    ep = Episode("loss of control", t, t, stop_s=t, peak=float(worst) / LOSS_OF_CONTROL_DEG)
    ep.explanation = {"verdict": f"loss of control ({channel} error {worst:.0f} deg)",
                      "channels": [channel], "component_type": "motor" if motors else "none",
                      "components": motors, "component_names": lost.component_names,
                      "evidence": [f"loss of control at {t:.2f} s: the {channel} error reached "
                                   f"{worst:.1f} deg, over {LOSS_OF_CONTROL_DEG:g} on every sample for "
                                   f"{LOSS_OF_CONTROL_HOLD_S:g} s"]
                      + ([f"saturation: motor {j} at its maximum command for {s:.2f} s in the "
                          f"{SATURATION_WINDOW_S:g} s before" for j, s in sorted(pinned.items())] if pinned
                         else ["no motor was pinned at its maximum before it"])}
    return lost, ep


def judge(episodes: list[Episode], counts: Counts, lost: LossOfControl | None, calibration: dict,
          calibrated: bool, envelope, dt: float, span: tuple) -> Verdict:
    """The verdict: `fault` (a loss of control, or any episode; the first names channel and components),
    `no fault`, or `inconclusive` with the reason (nothing airborne, the budget not calibrated, the data
    mostly repaired or outside the `envelope`). `span`: the first and last airborne times.

    Signals no flying vehicle produces (a ``plausibility`` episode, `quadfdd.flight.scoring.plausibility`) are a
    fault whatever the calibration, as a loss of control is (which still comes first), and explain the
    verdict: a sensor or logging fault instead of the statistics, which read those signals; a motor pinned
    at its maximum with the statistics' evidence on the same samples after its own."""
    cal = calibration or {}
    first = min(episodes, key=lambda e: (e.start_s, RULE_ORDER[e.rule])) if episodes else None
    c = counts
    airborne = max(c.airborne - c.settling, 1)
    outside_share, repaired_share = c.outside / airborne, c.repaired / airborne
    status, reason = "no fault", ""
    findings = sorted((e for e in episodes if e.rule == "plausibility"), key=lambda e: e.start_s)
    stats = sorted((e for e in episodes if e.rule not in ("plausibility", "loss of control")),
                   key=lambda e: (e.start_s, RULE_ORDER[e.rule]))
    sensor = next((e for e in findings if e.explanation["component_type"] == SENSOR), None)
    pinned = next((e for e in findings if e.explanation["component_type"] == "motor"), None)
    if lost is None and (sensor or pinned) is not None:
        first = sensor or pinned
    if lost is not None or findings:
        status = "fault"
    elif c.airborne == 0:
        status, reason = "inconclusive", "no airborne sample to score (disarmed, landed or below the minimum throttle)"
    elif not calibrated and cal.get("status") == "inconclusive":
        status, reason = "inconclusive", f"the false-alarm budget cannot be calibrated: {cal.get('reason', '')}"
    elif repaired_share > MAX_REPAIRED_SHARE:
        status, reason = "inconclusive", (f"{100 * repaired_share:.0f} % of the airborne samples were repaired by the "
                                          "log reader (interpolated, held or reordered), not measured")
    elif outside_share > MAX_OUTSIDE_SHARE:
        b = envelope.bounds()
        status, reason = "inconclusive", (
            f"{100 * outside_share:.0f} % of the flight lay outside what the healthy training flight covered "
            f"(median motor voltage {b['throttle'][0]:.2f}-{b['throttle'][1]:.2f} V, commanded tilt up to "
            f"{b['tilt_deg']:.1f} deg): train on flights of this manoeuvre")
    elif first is not None:
        status = "fault"
    # the first episode explains the verdict; a loss of control after it adds its evidence, and names
    # the motor pinned at its maximum when the first episode named none
    exp = dict(first.explanation) if first is not None and first.explanation is not None else {}
    other = next((e for e in stats if e.stop_s is None or e.stop_s >= first.start_s), None) if first else None
    if first is sensor and other is not None:
        exp["evidence"] = list(exp.get("evidence", [])) + [
            f"the {other.rule} rule alarmed at {other.start_s:.2f} s; what it would name is set aside: the signals "
            "it reads are implausible"]
    elif first is pinned and other is not None and other.explanation is not None:  # the statistics on those samples
        exp["evidence"] = list(exp.get("evidence", [])) + list(other.explanation.get("evidence", []))
        exp["channels"] = list(other.explanation.get("channels", []))
    lost_ep = next((e for e in episodes if e.rule == "loss of control"), None)
    if lost_ep is not None and first is not lost_ep:
        if not exp.get("components") and lost_ep.explanation["components"]:
            exp.update({k: lost_ep.explanation[k] for k in ("component_type", "components", "component_names")})
        exp["evidence"] = list(exp.get("evidence", [])) + lost_ep.explanation["evidence"]
        exp.setdefault("channels", lost_ep.explanation["channels"])
    minutes = c.scored * dt / 60.0
    return Verdict(status=status, reason=reason, detected=first is not None,
                   first_alarm_s=None if first is None else first.start_s,
                   first_rule=None if first is None else first.rule,
                   episodes=sorted(episodes, key=lambda e: (e.start_s, RULE_ORDER[e.rule])),
                   channels=exp.get("channels", []), component_type=exp.get("component_type", "none"),
                   components=exp.get("components", []), component_names=exp.get("component_names", []),
                   evidence=list(exp.get("evidence", [])), loss_of_control=lost,
                   outside_share=outside_share, repaired_share=repaired_share, counts=Counts(**c.to_dict()),
                   alarms_per_minute=(len(episodes) / minutes) if minutes > 0 else 0.0,
                   scored_from_s=span[0], scored_to_s=span[1])
