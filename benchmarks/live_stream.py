"""Does the stream side of `quadfdd live` keep up with a 222 Hz flight? Its cost per sample beside the
sample period.

Sends a real PX4 HIL log (RflyMAD, 222 Hz, from ``../shared/data``) as the MAVLink packets its
autopilot would send (`quadfdd.mavlink.replay`, written to a .tlog, so that no socket or sender
shares the measurement) and reads them back with `mavlink_samples`: the light decoder
(`quadfdd.mavlink.wire`), the vehicle's link (`quadfdd.mavlink.link.Link`: vehicle, sequence numbers, duplicates) and the sample assembly.
Prints the time per sample and per packet, beside the sample period, and the worst time between two
samples; the scoring (`LiveMonitor.update`) is `benchmarks/live.py`. Then the datagram parse apart: one
datagram per sample (whole frames, as an autopilot sends them) parsed alone and through the cut-tail carry
the live path uses (`quadfdd.mavlink.tails.CutTails`: what it costs a whole-frame stream), and the same
bytes cut in 100-byte datagrams (a serial-to-UDP bridge), interleaved, best of ``--repeat``. Each replay is repeated
``--repeat`` times (the machine is shared: the load is printed beside): the best replay's time per
sample, the worst replay's worst gap.

    PYTHONPATH=src python3 benchmarks/live_stream.py [--log rflymad/TestCase_1_2000000000.ulg] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from quadfdd.logs.read import read_log
from quadfdd.mavlink.replay import flight_rounds, write_tlog
from quadfdd.mavlink.stream import mavlink_samples

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def read_stream(path):
    """(seconds per sample, worst seconds between two samples, samples, packets) of the stream reader."""
    gaps, n = [], 0
    stream = mavlink_samples(str(path), timeout=1.0)
    start = last = time.perf_counter()
    for _ in stream:
        now = time.perf_counter()
        gaps.append(now - last)
        last, n = now, n + 1
    return (time.perf_counter() - start) / max(n, 1), max(gaps[1:], default=0.0), n, stream.summary()["packets"]


def datagram_parse(log, repeat: int) -> dict:
    """Thread CPU µs per packet (best of `repeat`) of the light decoder's compiled parse of each whole-frame
    datagram alone, of the same through `CutTails`, and of the stream cut in 100-byte datagrams through it."""
    from pymavlink.dialects.v20 import ardupilotmega as ml

    from quadfdd.mavlink.receive import decoder
    from quadfdd.mavlink.replay import pack
    from quadfdd.mavlink.roles import MESSAGES
    from quadfdd.mavlink.tails import CutTails

    parse = decoder(MESSAGES).parse
    decoder(MESSAGES).use_compiled()
    sender = ml.MAVLink(None, srcSystem=1, srcComponent=1)
    whole = [b"".join(pack(m, sender) for m in msgs) for _, msgs in flight_rounds(log)]
    stream = b"".join(whole)
    split = [stream[i:i + 100] for i in range(0, len(stream), 100)]
    packets = sum(len(parse(d)) for d in whole)
    best = {}
    for _ in range(repeat):
        c0 = time.thread_time()
        for d in whole:
            parse(d)
        c1 = time.thread_time()
        messages = CutTails(parse).messages
        for d in whole:
            messages(d, None)
        c2 = time.thread_time()
        messages, n = CutTails(parse).messages, 0
        for d in split:
            n += len(messages(d, None))
        c3 = time.thread_time()
        assert n == packets  # every packet of the split stream decoded
        for name, spent in (("alone", c1 - c0), ("carried", c2 - c1), ("split", c3 - c2)):
            best[name] = min(best.get(name, float("inf")), spent / packets * 1e6)
    return best


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--log", default="rflymad/TestCase_1_2000000000.ulg")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    path = DATA / args.log
    if not path.is_file():
        print(f"skipped: {path} is absent (the shared data live in ../shared/data)")
        return
    log = read_log(path)
    period = 1.0 / log.meta["rate_hz"]
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} (1 min)")
    with tempfile.TemporaryDirectory() as tmp:
        tlog = Path(tmp) / "stream.tlog"
        sent = write_tlog(flight_rounds(log), tlog)
        runs = [read_stream(tlog) for _ in range(args.repeat)]
    per, gap = min(r[0] for r in runs), max(r[1] for r in runs)
    n, packets = runs[0][2], runs[0][3]
    assert n == sent["rounds"] and packets == sent["messages"], (runs[0], sent)  # every packet, every sample
    print(f"log {args.log}: {n} samples at {log.meta['rate_hz']:g} Hz (period {period * 1e6:.0f} µs), "
          f"{packets} packets ({packets / n:.1f} per sample)")
    print(f"stream side: {per * 1e6:.1f} µs per sample = {per / period:.2f} sample periods "
          f"({per * n / packets * 1e6:.1f} µs per packet); worst time between two samples {gap * 1e6:.0f} µs "
          f"= {gap / period:.1f} periods")
    parsed = datagram_parse(log, args.repeat)
    print(f"datagram parse per packet (thread CPU, best of {args.repeat}): whole frames alone {parsed['alone']:.2f} µs, "
          f"through the cut-tail carry {parsed['carried']:.2f} µs ({parsed['carried'] / parsed['alone']:.2f}x); "
          f"the stream cut in 100-byte datagrams {parsed['split']:.2f} µs")
    print(f"load average {os.getloadavg()[0]:.1f} at the end")
    print(f"summary: {per * 1e6:.0f} µs per sample = {per / period:.2f} sample periods ({per * n / packets * 1e6:.0f} µs "
          f"per packet) on {path.name} ({n} samples, {packets} packets, period {period * 1e6:.0f} µs), best of "
          f"{args.repeat}; the worst time between two samples {gap * 1e3:.0f} ms")


if __name__ == "__main__":
    main()
