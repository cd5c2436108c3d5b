"""The explanation of an alarm episode: channels and motors from its window's samples."""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.fdd.result import Diagnosis

#: seconds before an alarm in which motors pinned at their maximum are evidence
SATURATION_WINDOW_S = 1.0


def _pause() -> None:
    """Let another thread run (an explanation in a live monitor's worker holds the interpreter between these
    pauses only, one step of a few milliseconds, not the interpreter's switch interval: a live sample waits
    for one step at most)."""
    time.sleep(0)


def _no_pause() -> None:
    pass


def explain(fdd, stages, t, vectors, n_motors: int, rule: str, pinned: dict, pause=_pause) -> dict:
    """Channels and motors of an alarm episode from its window's samples (the pipeline's coarse and fine
    verdicts on those samples); a pure function of its arguments, so it can run in another thread.

    `vectors` rows hold the monitored angles (3), the normalised commands (n_motors), then each stage's
    variables in `stages` order. `pause()` runs between its steps (default: let another thread run; an
    explanation computed at once, with no thread waiting on it, passes None: no pauses).
    """
    if pause is None:
        pause = _no_pause
    from quadfdd.fdd.stages import score_stage

    n = len(t)
    off = 3 + n_motors
    arrays = {}
    for s in stages:
        width = len(fdd.variables_[s])
        arrays[s] = vectors[:, off:off + width]
        off += width
    # the angles as an array where the namer reads them as they are, else the frame it centres
    angles = vectors[:, :3] if fdd.namer.angles_direct(fdd) else None
    run = None if angles is not None else pd.DataFrame(
        {schema.TIME: t, **{a: vectors[:, i] for i, a in enumerate(schema.ANGLES)}})
    det_mon = fdd.monitors_["detection"]
    det = score_stage(det_mon, arrays["detection"], 0, 1, fdd.namer.contribution, None,
                      fdd.namer.statistic_rule, None, names=fdd.variables_["detection"],
                      limits=fdd.rule_limits().detection_limits(det_mon))
    det.alarmed, det.first_alarm = True, 0
    pause()
    diag = Diagnosis(run=0, label=None, detected=True, first_alarm=0, delay=None, stages={"detection": det},
                     t=list(map(float, t)))
    if "coarse" in stages:
        diag.stages["coarse"] = score_stage(fdd.monitors_["coarse"], arrays["coarse"], 0, 1, fdd.namer.contribution,
                                            np.ones(n, dtype=bool), fdd.namer.statistic_rule, None,
                                            names=fdd.variables_["coarse"])
        pause()
    if "motor" in stages:
        diag.stages["motor"] = score_stage(fdd.monitors_["motor"], arrays["motor"], 0, 1, fdd.namer.contribution, None,
                                           fdd.namer.statistic_rule, None, names=fdd.variables_["motor"])
        pause()
    fdd.namer.coarse(fdd, diag, run, angles)
    pause()
    fdd.namer.fine(fdd, diag, run, arrays, window=n)
    if rule == "slow" and diag.component_type == "none":
        diag.evidence.append("slow rule: no motor's stage moved over its limits in the window that raised the mean, "
                             "so no motor is named")
    if pinned:
        diag.evidence.append("saturation: " + ", ".join(f"motor {j} at its maximum command for {s:.2f} s"
                                                        for j, s in sorted(pinned.items()))
                             + f" within {SATURATION_WINDOW_S:g} s before the alarm")
    return {"verdict": diag.verdict(), "channels": list(diag.channels), "component_type": diag.component_type,
            "components": list(diag.components), "component_names": list(diag.component_names),
            "channel_by_type": dict(diag.channel_by_type), "physics_channel": diag.physics_channel,
            "contributions": {s: dict(st.contributions) for s, st in diag.stages.items()},
            "statistics": {s: st.statistic for s, st in diag.stages.items()},
            "strengths": {s: float(st.strength) for s, st in diag.stages.items()},
            "alarmed": {s: bool(st.alarmed) for s, st in diag.stages.items()},
            "evidence": list(diag.evidence), "window_s": [float(t[0]), float(t[-1])], "n_samples": int(n)}
