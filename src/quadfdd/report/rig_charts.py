"""Charts and the HTML page of the rig study (`quadfdd.rig.study`)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from quadfdd.core import schema
from quadfdd.core.output import writes_report
from quadfdd.report.charts import save
from quadfdd.report.html import card, cards, figure, para, table, write_report

LABELS = {"psi": "yaw ψ", "theta": "pitch θ (file: roll)", "phi": "roll φ (file: pitch)"}
SHOWN = ("prior (table5)", "full (table5)", "prior (measured)", "OE+restoring (measured)")


def free_run_chart(frame, study, horizon_s=2.0):
    """Measured angles and each model's free runs of `horizon_s`, restarted at every window."""
    series = study["series"]["free_run"][horizon_s]
    w = series["_windows"]
    t = frame[schema.TIME].to_numpy()
    n_s1 = w.angles.shape[1]
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(11, 8))
    for k, a in enumerate(schema.ANGLES):
        ax = axes[k]
        ax.plot(t, np.rad2deg(frame[a].to_numpy()), color="k", lw=1.2, label="measured")
        for name, color in zip(SHOWN, ("tab:red", "tab:orange", "tab:blue", "tab:green")):
            pred = series[name]
            for j in range(w.n_windows):
                tw = series["_t0"][j] + np.arange(n_s1) * w.dt
                ax.plot(tw, np.rad2deg(pred[j, :, k]), color=color, lw=0.8, label=name if j == 0 else None)
        lim = np.rad2deg(np.abs(frame[a].to_numpy()).max()) * 2
        ax.set_ylim(-lim, lim)
        ax.set_ylabel(f"{LABELS[a]} (deg)")
    _legend_above(fig, axes[0], ncol=5)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"free runs of {horizon_s} s from the measured state, driven by the measured voltages")
    fig.tight_layout(rect=(0, 0, 1, 0.92))
    return fig


def _legend_above(fig, ax, ncol: int) -> None:
    """One legend for the figure, between its title and the axes: off the data."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.955), ncol=ncol, fontsize=8, frameon=False)


def horizon_chart(study):
    """RMS free-run error against the horizon, per angle and model."""
    rows = study["free_run"]
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.8))
    keys = sorted({(r["model"], r["params"]) for r in rows})
    for k, a in enumerate(schema.ANGLES):
        for model, par in keys:
            sel = sorted((r for r in rows if r["model"] == model and r["params"] == par), key=lambda r: r["horizon_s"])
            axes[k].loglog([r["horizon_s"] for r in sel], [r[a] for r in sel], marker="o",
                           ls="--" if par == "table5" else "-", label=f"{model} ({par})")
        axes[k].set_title(LABELS[a])
        axes[k].set_xlabel("horizon (s)")
    axes[0].set_ylabel("RMS error (deg)")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8, frameon=False)  # under the axes, off the data
    fig.tight_layout(rect=(0, 0.2, 1, 1))
    return fig


def closed_loop_chart(frame, study):
    """Reference, measurement and the simulated closed loops (the project's LQR) on the same references."""
    t = frame[schema.TIME].to_numpy()
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(11, 7.5))
    for k, a in enumerate(schema.ANGLES):
        ax = axes[k]
        ax.plot(t, np.rad2deg(frame[schema.REFS[k]]), color="0.6", lw=1, label="reference")
        ax.plot(t, np.rad2deg(frame[a]), color="k", lw=1.2, label="measured")
        for key, ang in study["series"]["closed_loop"].items():
            ax.plot(t, np.rad2deg(ang[:, k]), lw=0.9, label=f"simulated ({key})")
        ax.set_ylabel(f"{LABELS[a]} (deg)")
    _legend_above(fig, axes[0], ncol=4)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("closed loop on the measured square-wave references (simulator: this project's LQR)")
    fig.tight_layout(rect=(0, 0, 1, 0.92))
    return fig


def noise_chart(spectra, quant):
    """Rate noise spectra in a hold, measured against the simulator's sensors; quantisation in the title."""
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8), sharey=True)
    f = spectra["freq_hz"]
    for k, a in enumerate(schema.EULER_RATES):
        axes[k].semilogy(f, spectra["measured"][:, k], color="k", label="measured")
        axes[k].semilogy(f, spectra["simulated"][:, k], color="tab:blue", label="simulated")
        axes[k].set_title(f"{a} (RMS {spectra['rms_measured'][k]:.3g} vs {spectra['rms_simulated'][k]:.3g} rad/s)",
                          fontsize=9)
        axes[k].set_xlabel("frequency (Hz)")
    axes[0].set_ylabel("PSD (rad²/s²/Hz)")
    axes[0].legend(fontsize=8, loc="lower left")
    fig.suptitle(f"rate noise in a hold {spectra['hold_s'][0]}-{spectra['hold_s'][1]} s; angles on the "
                 f"encoder grid: {100 * quant['on_grid_share']:.1f} %, smallest change "
                 f"{np.rad2deg(quant['smallest_change_rad']):.4f}° (step {np.rad2deg(quant['encoder_step_rad']):.4f}°)",
                 fontsize=9)
    fig.tight_layout()
    return fig


@writes_report()
def write_rig_report(out: Path, frame, study, summary: dict, spectra, quant) -> Path:
    """Charts and index.html of the rig study in `out`."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    charts = {"free_run_2s.png": free_run_chart(frame, study, 2.0), "free_run_0.5s.png": free_run_chart(frame, study, 0.5),
              "horizons.png": horizon_chart(study), "closed_loop.png": closed_loop_chart(frame, study),
              "noise.png": noise_chart(spectra, quant)}
    for name, fig in charts.items():
        save(fig, out / name)
    sections = [
        ("Identification (output error, 0.5 s windows, 95 % cluster-robust intervals)",
         para("With restoring stiffness and offset (the model behind the 'measured' preset):")
         + table(summary["identification_restoring"])
         + para("Prior structure only (gains and motor lag):") + table(summary["identification"])),
        ("Free-run prediction error (RMS, degrees)", table(summary["free_run"]) + figure("horizons.png", "RMS free-run error (degrees) against the prediction horizon, per angle and model; dashed: Table 5 parameters")
         + figure("free_run_0.5s.png", "measured angles (black) and each model's 0.5 s free runs from the measured state") + figure("free_run_2s.png", "measured angles (black) and each model's 2 s free runs from the measured state")),
        ("Is the identified model better than Table 5?", table(summary["verdicts"])
         + "".join(para(n) for n in summary["notes"])),
        ("Closed loop (RMS, degrees, against the measurement)", table(summary["closed_loop"]) + figure("closed_loop.png", "reference (grey), measurement (black) and the simulated closed loops on the same references")),
        ("Sensor noise", table([summary["quantisation"]]) + figure("noise.png", "rate noise spectra in a hold: measured (black) against the simulator's sensors (blue)")),
    ]
    return write_report(out / "index.html", "quadfdd: the models against the measured Quanser rig", sections,
                        summary=at_a_glance(summary))


def at_a_glance(summary: dict) -> str:
    """Cards: the identified gains against Table 5, each model's 2 s free-run error, the closed loop."""
    ident = {r["parameter"]: r for r in summary["identification_restoring"]}
    gains = {k: f"{r['ratio']:.2f} x Table 5" for k, r in ident.items() if r.get("ratio") is not None}
    items = [card("identified gains", "", gains, title="identification")]
    longest = max((r["horizon_s"] for r in summary["free_run"]), default=None)
    for r in summary["free_run"]:
        if r["horizon_s"] == longest and r["params"] == "measured":
            items.append(card(f"{r['model']}: {max(r[a] for a in schema.ANGLES):.1f}° worst", "",
                              {a: f"{r[a]:.2f}°" for a in schema.ANGLES}, title=f"{longest:g} s free run, identified"))
    for r in summary["closed_loop"]:
        items.append(card(f"closed loop ({r['params']})", "", {a: f"{r[a]:.2f}°" for a in schema.ANGLES},
                          title="RMS against the rig"))
    return "<h2>At a glance</h2>" + para(
        "The identified parameters against the paper's Table 5 (ratios), the RMS error of each model's free runs "
        "from the measured state over the longest horizon, and the simulated closed loop against the measured "
        "angles (degrees).") + cards(items, legend=False)
