"""`live_vehicles.py`'s measurements on another checkout, in a worker process (`checkout_worker`): started as
``live_vehicles_worker.py --worker DIR --vehicles N --seconds S``, it imports DIR's package and benchmarks
(`live_vehicles.TREE`) and answers each request: ``worst``, ``mix`` (process CPU s per sample of
`run_untimed`), ``stream`` (`stream_by_fleet_size` at N and `GOAL_VEHICLES` vehicles, once)."""

from __future__ import annotations

import argparse
from pathlib import Path

import live_vehicles as lv  # first: it puts DIR's package and benchmarks first on the path
from checkout_worker import serve


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worker", type=Path, required=True)
    parser.add_argument("--vehicles", type=int, default=8)
    parser.add_argument("--seconds", type=float, default=12.0)
    args = parser.parse_args()
    logs, model = lv.hil_logs_and_model()
    worst, _ = lv.vehicle_datagrams(logs[0], args.vehicles, args.seconds)
    mixed, _ = lv.vehicle_datagrams(logs[0], args.vehicles, args.seconds, lv.REALISTIC_RATES)
    lv.decoder(lv.MESSAGES).use_compiled()
    light = lv.decoder(lv.MESSAGES).parse
    lv.run_untimed(model, worst[:2000], light, args.vehicles)  # compiled code loaded outside the timing

    def answer(what):
        if what == "stream":
            sizes = (args.vehicles, lv.GOAL_VEHICLES)
            return {str(k): v for k, v in lv.stream_by_fleet_size(logs[0], light, model.airframe_.n_motors, sizes,
                                                                    1).items()}
        return lv.run_untimed(model, worst if what == "worst" else mixed, light, args.vehicles)

    serve(answer)


if __name__ == "__main__":
    main()
