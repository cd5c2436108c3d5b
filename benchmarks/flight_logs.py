"""The pipeline on the shared real logs: the numbers of the README and docs/flight_scoring.md.

Run from the repository root (needs ../shared/data)::

    PYTHONPATH=src python benchmarks/flight_logs.py                       # print the tables
    PYTHONPATH=src python benchmarks/flight_logs.py --readme README.md --docs docs/flight_scoring.md

Per log: verdict at the default false-alarm budget, motors named, delay, pre-onset alarm share and
false alarms per flight-minute. Also times serial against Dask (local cluster of 2 processes)
scoring of the whole set and checks that both give the same results.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data"
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))


def _motors(s, key="components"):
    return ",".join(map(str, s.get(key) or [])) or "-"


def rflymad_table(rfly) -> str:
    from quadfdd.diagnosis.fleet import score_fleet

    res = score_fleet(rfly, None, 10.0, executor="serial")
    lines = ["| log | rate (Hz) | onset (s) | detected after onset | delay (s) | pre-onset alarm share | "
             "pre-onset false alarm | motors named (first alarm) | motors named (episode at the onset) | verdict |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for s in res.scores:
        lines.append(f"| {s['source']} | {s['rate_hz']:g} | {s['onset_s']:.3f} | {s['detected_after_onset']} | "
                     f"{s['delay_s']:.3f} | {s['false_alarm_rate']:.3f} | {s['false_alarm_before_onset']} | "
                     f"{_motors(s)} | {_motors(s, 'components_after_onset')} | {s['status']} |")
    reason = res.scores[0]["reason"] if res.scores else ""
    lines += ["", f"Each log trained on its own first 10 s of steady flight; verdict `inconclusive` because {reason}."]
    return "\n".join(lines)


def ardupilot_table(cut) -> str:
    from quadfdd.diagnosis.fleet import score_fleet
    from quadfdd.diagnosis.flight import FlightFDD
    from quadfdd.io.logs import read_log

    model = FlightFDD().fit([read_log(cut / "hover_good_prop_1.BIN")])
    names = ("hover_good_prop_1.BIN", "hover_good_prop_2.BIN", "hover_10mm_cut_1.BIN", "hover_25mm_cut_1.BIN")
    res = score_fleet([str(cut / n) for n in names], model, executor="serial")
    lines = ["| log | scored (s) | verdict | motors named | first alarm (s) | alarm share | alarms per flight-minute |",
             "|---|---|---|---|---|---|---|"]
    for s in res.scores:
        first = "-" if s["first_alarm_s"] is None else f"{s['first_alarm_s']:.1f}"
        lines.append(f"| {s['source']} | {s['scored_from_s']:.1f}-{s['scored_to_s']:.1f} | {s['status']} | "
                     f"{_motors(s)} | {first} | {s['alarm_rate']:.3f} | {s['alarms_per_minute']:.3f} |")
    cal = next((n for n in model.notes_ if n.startswith("false-alarm budget")), "")
    lines += ["", f"Trained on hover_good_prop_1 (the steady rows of its hover); {cal}."]
    return "\n".join(lines)


def fleet_line(every) -> str:
    from quadfdd.diagnosis.fleet import score_fleet
    from quadfdd.parallel import dask_client

    t0 = time.perf_counter()
    serial = score_fleet(every, None, 10.0, executor="serial")
    t_serial = time.perf_counter() - t0
    client = dask_client("local", workers=2)
    try:
        t0 = time.perf_counter()
        dask = score_fleet(every, None, 10.0, executor=client)
        t_dask = time.perf_counter() - t0
    finally:
        client.close()
    return (f"Fleet of {len(every)} logs (each trained on its own first 10 s): serial {t_serial:.2f} s, Dask local "
            f"cluster of 2 processes {t_dask:.2f} s (ratio {t_serial / t_dask:.2f}); identical results: "
            f"{serial.scores == dask.scores}.")


def main(argv=None):
    from readme_tables import replace_sections

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--readme", type=Path, default=None)
    ap.add_argument("--docs", type=Path, default=None)
    ap.add_argument("--no-fleet", action="store_true", help="Skip the serial-vs-Dask timing.")
    args = ap.parse_args(argv)
    if not DATA.is_dir():
        sys.exit("../shared/data is absent")
    rfly = sorted(str(p) for p in (DATA / "rflymad").glob("*.ulg"))
    cut = DATA / "ardupilot_cutprop"
    tables = {"rflymad": rflymad_table(rfly), "ardupilot": ardupilot_table(cut)}
    if not args.no_fleet:
        tables["fleet"] = fleet_line(rfly + sorted(str(p) for p in cut.glob("*.BIN")))
    for path in (args.readme, args.docs):
        if path is not None:
            replace_sections(path, tables)
    if args.readme is None and args.docs is None:
        for name, body in tables.items():
            print(f"<!-- tables:{name} -->\n{body}\n<!-- /tables:{name} -->\n")


if __name__ == "__main__":
    main()
