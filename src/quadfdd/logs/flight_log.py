"""`FlightLog`: a flight log on one time base (what `quadfdd.logs.read.read_log` returns), with its summary
for people and its chart."""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.vehicle.airframe import Airframe


@dataclass
class FlightLog:
    """A flight log on one time base.

    Attributes
    ----------
    frame : pandas.DataFrame of shape (n_samples, n_columns)
        Canonical columns (see the module docstring).
    meta : dict
        JSON-able: ``source``, ``format``, ``rate_hz``, ``n_samples``, ``start_s``, ``stop_s``,
        ``duration_s``, ``n_motors``, ``airframe``, ``topics_used`` (role -> topic), ``topics_present``,
        ``estimated`` (columns not measured), ``esc_rpm`` (bool), ``motor_model``, ``armed_source``,
        ``fault_onset`` (s or None), ``fault`` (dict or None), ``notes``, ``format_info``,
        ``repairs`` (list of ``{"kind", "stream", "start_s", "stop_s", "n", "note"}``, see
        `quadfdd.logs.timeline.repairs`; every note is in ``notes`` too), ``n_repaired`` and
        ``repaired_share`` (rows of the ``repaired`` column that are True, and their share).
    airframe : Airframe
    """

    frame: pd.DataFrame
    meta: dict
    airframe: Airframe

    @property
    def n_motors(self) -> int:
        return self.airframe.n_motors

    def to_frame(self) -> pd.DataFrame:
        """A copy of the frame."""
        return self.frame.copy()

    def before_onset(self, margin_s: float = 1.0) -> FlightLog:
        """The healthy flight of a labelled log: the rows more than `margin_s` before the fault onset,
        with the label dropped, e.g. to train a vehicle's model on its other faulty logs."""
        onset = self.meta.get("fault_onset")
        if onset is None:
            raise QuadfddError(f"{self.meta.get('source', 'the log')} has no labelled fault onset")
        keep = self.frame[schema.TIME].to_numpy(dtype=float) < float(onset) - float(margin_s)
        frame = self.frame[keep].reset_index(drop=True)
        meta = {**self.meta, "fault_onset": None, "fault": None, "n_samples": int(len(frame))}
        return FlightLog(frame, meta, self.airframe)

    def resampled(self, rate_hz: float) -> FlightLog:
        """The log on a uniform time base at `rate_hz` over the same span, with a note: continuous columns
        interpolated linearly, flags (armed, landed, repaired, any non-numeric column) the previous value;
        a row is repaired when either source row around it was. Training logs of different rates meet
        at one rate this way (reading the file again at that rate, ``read_log(rate_hz=)``, interpolates the
        raw streams instead: prefer it when the file is at hand)."""
        import numpy as np

        from quadfdd.logs.timeline.timebase import resample_linear, resample_previous, uniform_grid

        old = float(self.meta.get("rate_hz", float("nan")))
        t = self.frame[schema.TIME].to_numpy(dtype=float)
        grid = uniform_grid(float(t[0]), float(t[-1]), float(rate_hz))
        out = {schema.TIME: grid}
        for c in self.frame.columns:
            if c == schema.TIME:
                continue
            v = self.frame[c].to_numpy()
            if c == schema.REPAIRED:
                r = v.astype(bool)
                out[c] = resample_previous(t, r, grid, False) | resample_previous(t, np.r_[r[1:], r[-1:]], grid, False)
            elif c in (schema.ARMED, schema.LANDED) or not np.issubdtype(v.dtype, np.number) or v.dtype == bool:
                out[c] = resample_previous(t, v, grid, v[0])
            else:
                out[c] = resample_linear(t, v, grid)
        frame = pd.DataFrame(out)
        note = (f"{self.meta.get('source', 'the log')}: resampled from {old:g} Hz to {float(rate_hz):g} Hz "
                "(linear interpolation of the log's frame) to meet the other logs' rate")
        meta = {**self.meta, "rate_hz": float(rate_hz), "n_samples": int(len(frame)),
                "notes": [*self.meta.get("notes", []), note]}
        if schema.REPAIRED in frame:
            n = int(frame[schema.REPAIRED].sum())
            meta.update(n_repaired=n, repaired_share=n / max(len(frame), 1))
        return FlightLog(frame, meta, self.airframe)

    def summary(self) -> str:
        """A few lines for people: what was read, from where, what was estimated (each line escaped: a name
        read from the log cannot start a line of its own)."""
        m = self.meta
        lines = [
            f"{m['source']} ({m['format']}): {m['duration_s']:.1f} s from t = {m['start_s']:.2f} s, "
            f"{m['n_samples']} samples at {m['rate_hz']:g} Hz, {m['n_motors']} motors ({m['airframe']})",
            "topics used: " + ", ".join(f"{role}={src}" for role, src in m["topics_used"].items()),
            f"ESC rpm: {'measured' if m['esc_rpm'] else 'absent'}; estimated: "
            + (", ".join(m["estimated"]) if m["estimated"] else "nothing"),
            f"armed: {m['armed_source']}",
        ]
        systems = m.get("format_info", {}).get("systems")
        if systems:
            from quadfdd.logs.tlog import describe_systems

            lines.append(f"MAVLink system {m['format_info']['system']} read; the log holds {describe_systems(systems)}")
        if m.get("repairs") is not None:
            kinds = {}
            for r in m["repairs"]:
                kinds[r["kind"]] = kinds.get(r["kind"], 0) + 1
            lines.append(f"repaired: {m['n_repaired']} of {m['n_samples']} rows ({m['repaired_share']:.1%})"
                         + ("; repairs: " + ", ".join(f"{k} ×{v}" for k, v in kinds.items()) if kinds else ""))
        if m.get("fault"):
            f = m["fault"]
            if f["onset_s"] is None:
                lines.append(f"fault label ({f['source']}): healthy throughout")
            else:
                lines.append(f"fault label ({f['source']}): {f['label']} from {f['onset_s']:.3f} s, components "
                             f"{f['components'] or '-'}, efficiency {f['efficiency']}")
        lines += [f"note: {n}" for n in m["notes"]]
        from quadfdd.core.terminal import printable

        return "\n".join(printable(line) for line in lines)

    def plot(self, columns=None):
        """Stacked charts sharing one time axis: angles, rates, voltages, rotor speeds (or `columns` groups).

        Parameters
        ----------
        columns : list of list of str, optional
            One list of column names per panel.

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        n = self.n_motors
        groups = columns or [schema.ANGLES, schema.BODY_RATES, schema.voltages(n), schema.rotor_speeds(n)]
        groups = [[c for c in g if c in self.frame] for g in groups]
        groups = [g for g in groups if g]
        fig, axes = plt.subplots(len(groups), 1, sharex=True, figsize=(9, 2.2 * len(groups)), squeeze=False)
        t = self.frame[schema.TIME]
        onset = self.meta.get("fault_onset")
        for ax, group in zip(axes[:, 0], groups):
            for c in group:
                ax.plot(t, self.frame[c], lw=0.8, label=c)
            unit = schema.unit_of(group[0])
            ax.set_ylabel(unit)
            ax.legend(loc="upper right", fontsize="small", ncol=min(len(group), 4))
            if onset is not None:
                ax.axvline(onset, color="k", ls="--", lw=0.8)
        axes[-1, 0].set_xlabel("t (s)")
        axes[0, 0].set_title(self.meta["source"])
        fig.tight_layout()
        return fig
