"""How many 222 Hz vehicles one core keeps up with in `quadfdd live`: decode and score in one process, with
the light MAVLink decoder beside pymavlink's.

Fits a `FlightFDD` on two RflyMAD hardware-in-the-loop logs (their flight before the fault onset, 222 Hz,
``../shared/data``) and flies the third as N vehicles (system ids 1..N, each packed by its own sender with
its own sequence numbers), one UDP datagram per vehicle and sample as `quadfdd replay` sends them; vehicle
k's datagrams arrive k/N of a period after vehicle 0's (vehicles are not in step). The datagrams go through
the live path in this process, without a socket: each parsed afresh (`parse_datagram`, by the light
decoder or by pymavlink), the link of each vehicle and its sample assembly (`mavlink_samples`'s
`SampleStream` with `Vehicles`), and one `LiveMonitor` per vehicle. Measured:

- **CPU per sample** (the process's CPU time over the samples scored, in a run with nothing timed between
  them: a `time.thread_time` costs about a µs here): decode, link, assembly and score (each datagram parsed as
  the live path parses it: for a fleet whose assembly is compiled, its frames, `receive.lazy_parse`); in a second run
  the stream side and the scoring apart (the thread CPU time of each sample, and of its `update`); the
  same with pymavlink decoding, and the ratio; the stream side's stages apart (`stream_stages`: decoding,
  the links, the assembly); and the decoding alone (every datagram parsed), per packet,
  and the same packets read from a .tlog (pymavlink: its ``mavlogfile`` reader);
- **vehicles per core**: the sample period over the CPU per sample;
- **the stream side by the link's size**: the stream side alone with the N measured and with 100 vehicles on
  the link (the same number of samples each, the second half timed): one core's share is computed from the
  per-sample cost with N vehicles, and more vehicles' state meets the processor's caches;
- both for the worst case (every message `quadfdd replay` sends at the sample rate: five packets a sample)
  and for a **realistic message mix**: what the scorer reads at the sample rate (ATTITUDE, SERVO_OUTPUT_RAW)
  and the other messages at the stream rates PX4 configures for an onboard link (`REALISTIC_RATES`, from
  PX4-Autopilot's ``src/modules/mavlink/mavlink_main.cpp``, ``MAVLINK_MODE_ONBOARD``; the shared data hold
  no telemetry log to measure them from);
- **the worst wait of a stream**: the datagrams queued in arrival order on one core, each served for the
  thread CPU time it took here (`time.thread_time` from one sample to the next: its decoding, assembly
  and scoring): the longest any sample waited from its arrival to its score, at the N measured and, with
  the same service times, for other N up to the most one core keeps up with (the period over the CPU per
  sample) and for 100.

With ``--baseline DIR`` (a checkout, e.g. of the commit a session started from) the same per-sample CPU
(nothing timed between; worst case and realistic mix) and the stream side alone by the link's size are
measured on that checkout too, by this script's functions run on it in a worker process
(`live_vehicles_worker.py`), each request right after the same measurement here: interleaved.

    PYTHONPATH=src python3 benchmarks/live_vehicles.py [--vehicles 8] [--seconds 12] [--repeat 2] [--baseline DIR]
        [--readme README.md]
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: the tree measured: this one, or with ``--worker DIR`` the checkout DIR (the baseline, answering requests)
TREE = Path(sys.argv[sys.argv.index("--worker") + 1]).resolve() if "--worker" in sys.argv else ROOT
sys.path.insert(0, str(TREE / "src"))
sys.path.insert(0, str(TREE / "benchmarks"))

from live import LOGS, hil_logs_and_model  # noqa: E402
from quadfdd.cli.live import freeze_setup  # noqa: E402
from quadfdd.flight.live import LiveMonitor  # noqa: E402
from quadfdd.mavlink.receive import DatagramSource, SampleStream, decoder, parse_datagram  # noqa: E402
from quadfdd.mavlink.replay import flight_rounds, pack  # noqa: E402
from quadfdd.mavlink.roles import MESSAGES  # noqa: E402
from quadfdd.mavlink.stream import SampleAssembler  # noqa: E402
from quadfdd.mavlink.vehicles import Vehicles  # noqa: E402

GOAL_VEHICLES = 100
#: Hz of the messages an autopilot sends slower than the samples (PX4's onboard-link stream rates; HEARTBEAT
#: is sent at 1 Hz by the replay already); the others go at the sample rate
REALISTIC_RATES = {"ATTITUDE_TARGET": 10.0, "SYS_STATUS": 5.0, "EXTENDED_SYS_STATE": 5.0, "BATTERY_STATUS": 0.5,
                   "HEARTBEAT": 1.0}


class _Closed:
    def close(self):
        pass


def vehicle_datagrams(log, n_vehicles: int, seconds: float, rates=None):
    """(arrival s, datagram) of `n_vehicles` copies of `log`'s first `seconds`, in arrival order; and the
    packets a datagram holds on average. `rates` (Hz by message type; None: every message at the sample rate):
    a message of such a type is sent only in the first round of each of its periods."""
    from pymavlink.dialects.v20 import ardupilotmega as ml

    t0 = log.frame["t"].iloc[0]
    rounds = [(t, msgs) for t, msgs in flight_rounds(log) if t - t0 <= seconds]
    if rates:
        slots, kept = {}, []
        for t, msgs in rounds:
            chosen = []
            for m in msgs:
                rate = rates.get(m.get_type())
                if rate is not None:
                    slot = int((t - t0) * rate)
                    if slots.get(m.get_type()) == slot:
                        continue
                    slots[m.get_type()] = slot
                chosen.append(m)
            kept.append((t, chosen))
        rounds = kept
    period = 1.0 / log.meta["rate_hz"]
    out = []
    for k in range(n_vehicles):
        sender = ml.MAVLink(None, srcSystem=k + 1, srcComponent=1)
        lag = k / n_vehicles * period
        out += [(t + lag, b"".join(pack(m, sender) for m in msgs)) for t, msgs in rounds]
    out.sort(key=lambda x: x[0])
    return out, sum(len(msgs) for _, msgs in rounds) / len(rounds)


def datagram_source(datagrams, parse, vehicles):
    """The `DatagramSource` of `datagrams` parsed by `parse` as the live path parses them for `vehicles`: where the
    tree measured hands the light decoder's intact datagrams over as their frames (`receive.lazy_parse`, a fleet
    whose assembly is compiled reads the fields from the bytes), so does this source."""
    lazy = stage_parse(parse, vehicles)
    return DatagramSource(datagrams, parse) if lazy is parse else DatagramSource(datagrams, parse, lazy=lazy)


def stage_parse(parse, vehicles):
    """What parses a datagram no cut tail is joined to on the live path, for `vehicles`: `parse`, or the light
    decoder's `parse_lazy` where the tree measured has it and hands its frames to `vehicles`."""
    import quadfdd.mavlink.receive as receive

    light = decoder(MESSAGES)
    lazy_parse = getattr(receive, "lazy_parse", None)
    if parse == light.parse and lazy_parse is not None and lazy_parse(vehicles):
        return light.parse_lazy
    return parse


def run_untimed(model, datagrams, parse, n_vehicles: int) -> float:
    """Process CPU s per sample of the live path on `datagrams`, nothing timed between (a `time.thread_time`
    costs about a µs here: the timed `run` spends two a sample)."""
    vehicles = Vehicles("all", SampleAssembler(model.airframe_.n_motors))
    stream = SampleStream(_Closed(), "benchmark", vehicles, 1.0, None, vehicles, recorded=True, wanted=MESSAGES)
    stream.source = datagram_source([d for _, d in datagrams], parse, vehicles)
    monitors = {k + 1: LiveMonitor(model, background=True) for k in range(n_vehicles)}
    freeze_setup()  # as `quadfdd live` does once its monitors are built
    n, c0 = 0, time.process_time()
    for system, sample in stream:
        monitors[system].update(sample)
        n += 1
    cpu = time.process_time() - c0
    for mon in monitors.values():
        mon.close()
    gc.unfreeze()
    return cpu / n


def run(model, datagrams, parse, n_vehicles: int):
    """(process CPU s, samples, per sample: its arrival s, its thread CPU s and that of its scoring) of the
    live path on `datagrams`."""
    arrivals = deque(t for t, _ in datagrams)
    vehicles = Vehicles("all", SampleAssembler(model.airframe_.n_motors))
    stream = SampleStream(_Closed(), "benchmark", vehicles, 1.0, None, vehicles, recorded=True, wanted=MESSAGES)
    stream.source = datagram_source([d for _, d in datagrams], parse, vehicles)
    # each vehicle's monitor built beforehand: the steady state is measured, not the first sample's set-up
    monitors = {k + 1: LiveMonitor(model, background=True) for k in range(n_vehicles)}
    freeze_setup()  # as `quadfdd live` does once its monitors are built
    when, cost, scoring, seen = [], [], [], 0
    clock = time.thread_time
    c0 = time.process_time()
    t_last = clock()
    for system, sample in stream:
        t_score = clock()
        monitors[system].update(sample)
        while seen < stream.source.counts["datagrams"]:  # the arrival of the datagram this sample came in
            t_arrival = arrivals.popleft()
            seen += 1
        now = clock()
        when.append(t_arrival)
        cost.append(now - t_last)
        scoring.append(now - t_score)
        t_last = now
    cpu = time.process_time() - c0
    for mon in monitors.values():
        mon.close()
    gc.unfreeze()
    return cpu, len(cost), np.asarray(when), np.asarray(cost), np.asarray(scoring)


def full_collection(model, n_vehicles: int) -> dict:
    """Thread CPU s of one full collection of the garbage collector with `n_vehicles` monitors built: as set
    up, and with the set-up frozen (`freeze_setup`, as `quadfdd live` does)."""
    monitors = [LiveMonitor(model, background=True) for _ in range(n_vehicles)]
    out = {}
    for name in ("as set up", "frozen"):
        if name == "frozen":
            freeze_setup()
        c0 = time.thread_time()
        gc.collect()
        out[name] = time.thread_time() - c0
    gc.unfreeze()
    for mon in monitors:
        mon.close()
    return out


def recorded_decoding(datagrams, parse, repeat: int) -> dict:
    """Thread CPU per packet of reading the same packets from a .tlog: `recorded_messages` and pymavlink's
    ``mavlogfile`` (what ``quadfdd live x.tlog`` used before the light decoder)."""
    import struct
    import tempfile

    from pymavlink import mavutil

    from quadfdd.mavlink.receive import recorded_messages

    best = {}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "vehicles.tlog"
        with open(path, "wb") as fh:
            for t, data in datagrams:
                stamp = struct.pack(">Q", int(round(t * 1e6)))
                fh.write(b"".join(stamp + m.get_msgbuf() for m in parse(data)))
        for _ in range(repeat):
            c0 = time.thread_time()
            n = sum(1 for _ in recorded_messages(path, decoder(MESSAGES)))
            c1 = time.thread_time()
            conn = mavutil.mavlogfile(str(path))
            while conn.recv_match(blocking=False) is not None:
                pass
            conn.close()
            c2 = time.thread_time()
            for name, spent in (("light", (c1 - c0) / n), ("pymavlink", (c2 - c1) / n)):
                best[name] = min(best.get(name, spent), spent)
    return best


def links_alone(messages, n_motors: int) -> None:
    """The parsed datagrams' messages through the vehicles' links alone: `Vehicles.admit` of each (the `Link`
    objects), or with the links compiled their one call a datagram (`LinkArrays.admit` of its rows)."""
    vehicles = Vehicles("all", SampleAssembler(n_motors))
    arrays = getattr(vehicles, "arrays", None)
    if arrays is None:
        admit = vehicles.admit
        for batch in messages:
            for msg in batch:
                admit(msg, 0.0, None)
        return
    from quadfdd.mavlink.fleet_links import rows_of

    for batch in messages:
        rows, i = batch.rows if getattr(batch, "rows", None) is not None else rows_of(batch), 0
        while i < len(batch):
            i, _ = arrays.admit(rows, i, 0.0, None)
        arrays.take_new()


def stream_stages(datagrams, parse, n_motors: int, repeat: int) -> dict:
    """Thread CPU per sample of each stage of the stream side, apart (best of `repeat`): ``decode`` (every
    datagram parsed), ``link`` (the parsed messages through the vehicles' links alone, `links_alone`) and
    ``assembly`` (through `Vehicles.feed_from`, the link and the assembly, less the link alone); each datagram
    parsed as the live path parses it (`stage_parse`)."""
    parse = stage_parse(parse, Vehicles("all", SampleAssembler(n_motors)))
    messages = [parse(data) for _, data in datagrams]
    best = {}
    for _ in range(repeat):
        c0 = time.thread_time()
        for _, data in datagrams:
            parse(data)
        c1 = time.thread_time()
        links_alone(messages, n_motors)
        c2 = time.thread_time()
        vehicles = Vehicles("all", SampleAssembler(n_motors))
        feed_from, n, wanted = vehicles.feed_from, 0, frozenset(MESSAGES)  # the types wanted as `SampleStream` has them
        for batch in messages:  # a datagram's messages in one call up to each sample, as the stream feeds them
            i, size = 0, len(batch)
            while i < size:
                i, sample = feed_from(batch, i, 0.0, None, wanted)
                if sample is None:
                    break
                n, i = n + 1, i + 1
        c3 = time.thread_time()
        for name, spent in (("decode", c1 - c0), ("link", c2 - c1), ("assembly", (c3 - c2) - (c2 - c1))):
            best[name] = min(best.get(name, np.inf), spent / n)
    return best


def stream_by_fleet_size(log, parse, n_motors: int, sizes, repeat: int, samples: int = 60_000) -> dict:
    """Thread CPU per sample of the stream side alone (no scoring), by the number of vehicles on the link: each
    of `sizes` vehicles flying the same number of `samples` in all of `log` in the worst case, timed over the
    second half (every vehicle heard and its rates known), the sizes in turn, best of `repeat`."""
    rate = log.meta["rate_hz"]
    flights = {size: [d for _, d in vehicle_datagrams(log, size, samples / size / rate)[0]] for size in sizes}
    best = {}
    for _ in range(repeat):
        for size, datagrams in flights.items():
            vehicles = Vehicles("all", SampleAssembler(n_motors))
            stream = SampleStream(_Closed(), "benchmark", vehicles, 1.0, None, vehicles, recorded=True, wanted=MESSAGES)
            stream.source = datagram_source(datagrams, parse, vehicles)
            half, n, c0 = len(datagrams) // 2, 0, None
            for _ in stream:
                if c0 is None and stream.source.counts["datagrams"] >= half:
                    n, c0 = 0, time.thread_time()
                n += 1
            best[size] = min(best.get(size, np.inf), (time.thread_time() - c0) / n)
    return best


def worst_wait(arrivals, service) -> float:
    """The longest a sample waits from its arrival to the end of its service, served one after the other."""
    done, worst = -np.inf, 0.0
    for t, s in zip(arrivals, service):
        done = max(done, t) + s
        worst = max(worst, done - t)
    return worst


def capacity(run_result, per: float, period: float) -> dict:
    """Vehicles per core and worst waits of one timed run and `per`, the CPU per sample untimed: the stream
    side and scoring of the timed run, the vehicles one core keeps up with, and the worst wait for N vehicles
    with the timed run's service times (each with its timing's cost: a little longer than untimed)."""
    _, n, when, cost, scoring = run_result
    n_core = max(int(period / per), 1)  # the most whose mean load fits in one core

    def wait_for(k):  # the same service times, arriving as k vehicles send them: one every period / k
        return worst_wait(np.arange(len(cost)) * (period / k), cost)

    shares = (0.25, 0.5, 0.75, 0.9, 1.0)
    counts = sorted({max(int(round(f * n_core)), 1) for f in shares} | {GOAL_VEHICLES})
    return {"per": per, "stream": float(np.mean(cost - scoring)), "score": float(np.mean(scoring)),
            "per_core": period / per, "n_core": n_core, "here": worst_wait(when, cost),
            "waits": {k: wait_for(k) for k in counts}, "n_samples": n}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=8)
    parser.add_argument("--seconds", type=float, default=12.0, help="Of the flight each vehicle flies.")
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--readme", type=Path, default=None, help="Write the table between its markers there.")
    parser.add_argument("--baseline", type=Path, default=None,
                        help="A checkout measured in a worker process, interleaved with this tree.")
    args = parser.parse_args()
    shared = hil_logs_and_model()
    if shared is None:
        return
    from pymavlink.dialects.v20 import ardupilotmega as ml

    logs, model = shared
    period = 1.0 / model.rate_hz_
    datagrams, packets = vehicle_datagrams(logs[0], args.vehicles, args.seconds)
    mixed, mixed_packets = vehicle_datagrams(logs[0], args.vehicles, args.seconds, REALISTIC_RATES)
    compiled = decoder(MESSAGES).use_compiled()  # as a UDP stream parses its datagrams
    light = decoder(MESSAGES).parse

    def reference(data):
        return parse_datagram(ml.MAVLink(None), data)  # a fresh parser per datagram, as before the light one

    baseline = None
    if args.baseline is not None:
        from checkout_worker import CheckoutWorker

        baseline = CheckoutWorker(ROOT / "benchmarks" / "live_vehicles_worker.py", args.baseline.resolve(),
                                  ["--vehicles", str(args.vehicles), "--seconds", str(args.seconds)])
    load0 = os.getloadavg()[0]
    run(model, datagrams[:2000], light, args.vehicles)  # compiled code loaded, caches warm, outside the timing
    best, untimed, base = {}, {}, {}
    for _ in range(args.repeat):
        for name, data, parse in (("light", datagrams, light), ("pymavlink", datagrams, reference),
                                  ("mix", mixed, light)):
            got = run(model, data, parse, args.vehicles)
            if name not in best or got[0] < best[name][0]:
                best[name] = got
            untimed[name] = min(untimed.get(name, np.inf), run_untimed(model, data, parse, args.vehicles))
            if baseline is not None and name != "pymavlink":  # the same measurement on the baseline, right after
                base[name] = min(base.get(name, np.inf), baseline.ask("worst" if name == "light" else "mix"))
    decoding = {}  # the parse of every datagram alone, thread CPU per packet
    for name, parse in (("light", light), ("pymavlink", reference)):
        for _ in range(args.repeat):
            c0 = time.thread_time()
            for _, data in datagrams:
                parse(data)
            spent = (time.thread_time() - c0) / (len(datagrams) * packets)
            decoding[name] = min(decoding.get(name, spent), spent)
    recorded = recorded_decoding(datagrams, light, args.repeat)
    collection = full_collection(model, args.vehicles)
    stages = {name: stream_stages(data, light, model.airframe_.n_motors, args.repeat)
              for name, data in (("light", datagrams), ("mix", mixed))}
    by_size, base_size = {}, {}
    for _ in range(args.repeat):  # each size here, then on the baseline
        for size, spent in stream_by_fleet_size(logs[0], light, model.airframe_.n_motors,
                                                (args.vehicles, GOAL_VEHICLES), 1).items():
            by_size[size] = min(by_size.get(size, np.inf), spent)
        if baseline is not None:
            for size, spent in baseline.ask("stream").items():
                base_size[int(size)] = min(base_size.get(int(size), np.inf), spent)
    if baseline is not None:
        baseline.close()
    load1 = os.getloadavg()[0]
    cap = {name: capacity(got, untimed[name], period) for name, got in best.items()}
    light_cap, ref_cap, mix_cap = cap["light"], cap["pymavlink"], cap["mix"]

    def us(x):
        return f"{x * 1e6:.1f} µs" if x < 1e-3 else f"{x * 1e3:.2f} ms"

    def met(n):
        return "met" if n >= GOAL_VEHICLES else "not met"

    rates = ", ".join(f"{k} {v:g} Hz" for k, v in REALISTIC_RATES.items())
    lines = [
        f"{args.vehicles} vehicles flying the first {args.seconds:g} s of {LOGS[0]} ({light_cap['n_samples']} samples "
        f"at {model.rate_hz_:g} Hz, period {us(period)}), in one process; best of {args.repeat} by CPU; load average "
        f"{load0:.1f} at the start, {load1:.1f} at the end, on {os.cpu_count()} cores; the light decoder's frames found "
        f"by {'the compiled scan (numba)' if compiled else 'its plain loop (numba absent)'}. **Worst case**: one datagram of "
        f"{packets:.1f} packets per vehicle and sample (every message of `quadfdd replay` at the sample rate). "
        f"**Realistic message mix**: ATTITUDE and SERVO_OUTPUT_RAW at the sample rate, {rates} (PX4's onboard-link "
        f"stream rates), {mixed_packets:.1f} packets per sample",
        "",
        "| per sample (process CPU) | worst case, light decoder | worst case, pymavlink | pymavlink / light | "
        "realistic mix, light decoder |",
        "|---|---|---|---|---|",
        f"| decode, link, assembly and score (`LiveMonitor.update`; nothing timed between) | {us(light_cap['per'])} | "
        f"{us(ref_cap['per'])} | "
        f"{ref_cap['per'] / light_cap['per']:.2f} | {us(mix_cap['per'])} |",
        f"| the stream side (decode, link, assembly; thread CPU) | {us(light_cap['stream'])} | "
        f"{us(ref_cap['stream'])} | {ref_cap['stream'] / light_cap['stream']:.2f} | {us(mix_cap['stream'])} |",
        *(f"| of which {label} (apart, thread CPU) | {us(stages['light'][key])} | - | - | {us(stages['mix'][key])} |"
          for key, label in (("decode", "the decoding (each datagram parsed afresh, as the live path parses it: for a fleet "
                                        "assembled by compiled code its frames found and checked, a message built "
                                        "only where asked for)"),
                             ("link", "the links (the vehicle, sequence numbers; `links_alone`)"),
                             ("assembly", "the sample assembly (`Vehicles.feed_from` less the links)"))),
        f"| of which the rest: the stages together, not apart (the stream's loop and its timing, each stage slower "
        f"beside the others: caches) | {us(light_cap['stream'] - sum(stages['light'].values()))} | - | - | "
        f"{us(mix_cap['stream'] - sum(stages['mix'].values()))} |",
        f"| the decoding alone (each datagram parsed afresh), per packet | {us(decoding['light'])} | "
        f"{us(decoding['pymavlink'])} | {decoding['pymavlink'] / decoding['light']:.2f} | - |",
        f"| reading the same packets from a .tlog (live on a recorded stream; pymavlink: its `mavlogfile`), per "
        f"packet | {us(recorded['light'])} | {us(recorded['pymavlink'])} | "
        f"{recorded['pymavlink'] / recorded['light']:.2f} | - |",
        f"| the stream side alone (no scoring; steady state, thread CPU) with {args.vehicles} vehicles on the link; with "
        f"{GOAL_VEHICLES} | {us(by_size[args.vehicles])}; {us(by_size[GOAL_VEHICLES])} | - | - | - |",
        f"| the scoring (`LiveMonitor.update`, thread CPU) | {us(light_cap['score'])} | {us(ref_cap['score'])} | - | "
        f"{us(mix_cap['score'])} |",
        f"| vehicles at {model.rate_hz_:g} Hz one core keeps up with (period / CPU per sample) | "
        f"{light_cap['per_core']:.1f} | {ref_cap['per_core']:.1f} | - | {mix_cap['per_core']:.1f} |",
        "",
        f"The worst wait of a stream on the scorer (queued on one core, each sample served for the thread CPU it "
        f"took, the monitors built beforehand): {us(light_cap['here'])} with the {args.vehicles} vehicles measured "
        f"(realistic mix {us(mix_cap['here'])}); with the same service times for N vehicles (one datagram every "
        f"period / N):",
        "",
    ]
    for label, c in (("worst case", light_cap), ("realistic mix", mix_cap)):
        lines += [
            f"| {label}: vehicles | " + " | ".join(str(n) for n in c["waits"]) + " |",
            "|---|" + "---|" * len(c["waits"]),
            "| worst wait | " + " | ".join(f"{us(w)} ({w / period:.1f} periods)" for w in c["waits"].values()) + " |",
            "",
        ]
    if baseline is not None:
        n_base = {name: period / base[name] for name in base}
        lines += [
            f"Against the session's start, commit {baseline.commit} (these measurements on that checkout in a worker process, `live_vehicles_worker.py`, "
            f"each measurement there right after the same one here; best of {args.repeat}):",
            "",
            f"| per sample | this tree | commit {baseline.commit} | {baseline.commit} / this tree |",
            "|---|---|---|---|",
            *(f"| {label} | {us(mine)} | {us(theirs)} | {theirs / mine:.2f} |" for label, mine, theirs in (
                ("worst case: decode, link, assembly and score (process CPU, nothing timed between)", untimed["light"],
                 base["light"]),
                ("realistic mix: the same", untimed["mix"], base["mix"]),
                (f"the stream side alone (thread CPU), {args.vehicles} vehicles on the link", by_size[args.vehicles],
                 base_size[args.vehicles]),
                (f"the stream side alone, {GOAL_VEHICLES} vehicles on the link", by_size[GOAL_VEHICLES],
                 base_size[GOAL_VEHICLES]))),
            f"| vehicles at {model.rate_hz_:g} Hz one core keeps up with, worst case; realistic mix | "
            f"{light_cap['per_core']:.1f}; {mix_cap['per_core']:.1f} | {n_base['light']:.1f}; {n_base['mix']:.1f} | - |",
            ""]
    lines += [
        f"The set-up's objects (models, monitors, libraries) are kept out of the garbage collector's full collections "
        f"(`gc.freeze`, as `quadfdd live` does once its monitors are built): one full collection takes "
        f"{us(collection['as set up'])} of thread CPU with the {args.vehicles} monitors as set up, a pause every "
        f"stream of the link would wait out, and {us(collection['frozen'])} with the set-up frozen.",
        ""]
    lines.append(
        f"One core keeps up with {light_cap['n_core']} vehicles at {model.rate_hz_:g} Hz in the worst case and "
        f"{mix_cap['n_core']} with the realistic message mix (their mean load fits in it; the worst wait above). "
        f"Goal >= {GOAL_VEHICLES}: {met(light_cap['n_core'])} in the worst case, {met(mix_cap['n_core'])} with the "
        f"realistic mix.")
    worst = stages["light"]
    lines.append(
        f"Where the worst case's time goes: {GOAL_VEHICLES} vehicles leave {us(period / GOAL_VEHICLES)} of CPU per sample "
        f"in all; it spends {us(light_cap['per'])}, of which the stream side {us(light_cap['stream'])} (the decoding "
        f"{us(worst['decode'])}, the links {us(worst['link'])} and the assembly {us(worst['assembly'])} apart, "
        f"{us(light_cap['stream'] - sum(worst.values()))} more together) and the scoring {us(light_cap['score'])}; "
        f"the assembly is Python run per message ({packets:.1f} a sample), the links "
        f"{'one compiled call a datagram (numba)' if compiled else 'Python run per message'}. With {GOAL_VEHICLES} vehicles "
        f"rather than {args.vehicles} on the link the stream side alone costs "
        f"{by_size[GOAL_VEHICLES] / by_size[args.vehicles]:.2f} times as much a sample.")
    table = "\n".join(lines)
    print(table)
    print(f"summary: one core keeps up with {light_cap['n_core']} vehicles at {model.rate_hz_:g} Hz, every message at "
          f"the sample rate (decode + score {us(light_cap['per'])} per sample, the worst wait at "
          f"{light_cap['n_core']} {us(light_cap['waits'][light_cap['n_core']])}; with pymavlink decoding "
          f"{ref_cap['per_core']:.1f}), {mix_cap['n_core']} with the realistic message mix ({us(mix_cap['per'])}, the "
          f"worst wait at {mix_cap['n_core']} {us(mix_cap['waits'][mix_cap['n_core']])}); goal >= {GOAL_VEHICLES}: "
          f"{met(light_cap['n_core'])} in the worst case, {met(mix_cap['n_core'])} with the realistic mix")
    if args.readme is not None:
        from readme_tables import replace_sections

        replace_sections(args.readme, {"vehicles": table})


if __name__ == "__main__":
    main()
