"""Throughput of PCAMonitor against a plain numpy reference and other PCA-monitoring libraries.

Prints samples per second of T² + SPE (and with contributions) on n × m data, the ratio to a plain
numpy computation of the same statistics written below, and the per-sample latency of the online
path. process-improve and erdogant/pca are timed when they are installed (else skipped with a
note). Goals (`docs/performance.md` § Goals): batch within 2× of the numpy reference, online <= 20 µs
per sample; against the fair references (numpy chunked into a preallocated buffer; numba kernels):
T² + SPE >= 60 M samples/s, with both RBC contributions >= 10 M/s, score_one <= 2 µs.

    PYTHONPATH=src python3 benchmarks/monitor.py [--n 1000000] [--m 16] [--components 4]
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np

from quadfdd.core.threads import one_blas_thread
from quadfdd.monitoring import PCAMonitor, kernels

#: the headline numbers, for the closing summary line (`benchmarks/readme_benchmarks.py` reads it)
FOUND: dict = {}


def met(ok: bool) -> str:
    return "met" if ok else "not met"


def best_time(function, repeat: int) -> float:
    """Shortest wall time of `repeat` calls (the least disturbed by other load)."""
    return best_times([function], repeat)[0]


def best_times(functions, repeat: int) -> list[float]:
    """Shortest wall time of each function, calls interleaved so that load hits all alike."""
    times = [[] for _ in functions]
    for _ in range(repeat):
        for function, record in zip(functions, times):
            start = time.perf_counter()
            function()
            record.append(time.perf_counter() - start)
    return [min(record) for record in times]


def reference_statistics(x, mean, scale, loadings, eigenvalues):
    """T² and SPE in plain numpy: scale, project, reconstruct."""
    z = (x - mean) / scale
    t = z @ loadings
    t2 = (t**2) @ (1.0 / eigenvalues)
    e = z - t @ loadings.T
    return t2, np.sum(e**2, axis=1)


def reference_contributions(x, mean, scale, loadings, eigenvalues):
    """Eq. 12 (Kourti–MacGregor positive parts) and Eq. 13 contributions in plain numpy."""
    z = (x - mean) / scale
    t = z @ loadings
    t2_contrib = sum(np.maximum((t[:, [a]] / eigenvalues[a]) * loadings[:, a] * z, 0.0)
                     for a in range(loadings.shape[1]))
    e = z - t @ loadings.T
    squared = e**2
    spe_contrib = np.sign(e) * squared / squared.sum(axis=1, keepdims=True)
    return t2_contrib, spe_contrib


def reference_one(x, mean, scale, loadings, eigenvalues):
    """One sample in plain numpy, as a user would write it."""
    z = (x - mean) / scale
    t = z @ loadings
    e = z - t @ loadings.T
    return float(np.sum(t**2 / eigenvalues)), float(e @ e)


def make_data(rng, n, m, factors=4):
    latent = rng.standard_normal((n, factors))
    weights = np.random.default_rng(1).standard_normal((factors, m))
    return (latent @ weights + 0.3 * rng.standard_normal((n, m))) * 5.0 + 20.0


def blas_note() -> str:
    try:
        from threadpoolctl import threadpool_info

        info = [f"{p.get('internal_api')} {p.get('architecture', '')} threads={p.get('num_threads')}"
                for p in threadpool_info() if p.get("user_api") == "blas"]
        return "; ".join(info) or "unknown"
    except ImportError:
        return "threadpoolctl not installed"


def rate(n, seconds) -> str:
    return f"{n / seconds:12,.0f} samples/s"


def bench_process_improve(train, test, a, repeat, erdogant_n):
    try:
        from process_improve.multivariate.methods import PCA, MCUVScaler
    except ImportError as exc:
        print(f"  process-improve: skipped (not installed: {exc})")
        return
    scaler = MCUVScaler().fit(train)
    model = PCA(n_components=a).fit(scaler.transform(train))
    seconds = best_time(lambda: model.diagnose(scaler.transform(test)), repeat)
    print(f"  process-improve diagnose   n={len(test):>9,}: {rate(len(test), seconds)}")
    return seconds / len(test)


def bench_erdogant(train, test, a, repeat, erdogant_n):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            from pca import pca
    except ImportError as exc:
        print(f"  erdogant/pca: skipped (not installed: {exc})")
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = pca(n_components=a, normalize=True, verbose=0)
        model.fit_transform(train[:erdogant_n])  # its fit scores the training set just as slowly
        test = test[:erdogant_n]  # about 2,000 samples/s: a larger slice takes minutes
        seconds = best_time(lambda: model.transform(test, update_outlier_params=False, verbose=0), 1)
    print(f"  erdogant/pca transform     n={len(test):>9,}: {rate(len(test), seconds)}")
    return seconds / len(test)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1_000_000, help="samples scored")
    parser.add_argument("--m", type=int, default=16, help="variables")
    parser.add_argument("--components", type=int, default=4)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--others-n", type=int, default=100_000,
                        help="samples given to process-improve")
    parser.add_argument("--erdogant-n", type=int, default=2_000,
                        help="samples given to erdogant/pca (much slower)")
    parser.add_argument("--online", type=int, default=20_000, help="samples scored one by one")
    parser.add_argument("--skip-others", action="store_true",
                        help="do not time process-improve and erdogant/pca")
    args = parser.parse_args()
    started = time.perf_counter()

    rng = np.random.default_rng(0)
    train = make_data(rng, 20_000, args.m)
    test = make_data(rng, args.n, args.m)
    monitor = PCAMonitor(n_components=args.components).fit(train)
    model = (monitor.mean_, monitor.scale_, monitor.components_.T, monitor.eigenvalues_[: args.components])
    print(f"PCAMonitor benchmark: n={args.n:,} m={args.m} A={args.components}, BLAS: {blas_note()}")
    print(f"  machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the start "
          f"(above {os.cpu_count()}: other jobs share the cores; compare the ratios, not the rates); "
          f"numba kernels: {'yes' if kernels.have_numba() else 'no (numpy path)'}")
    if os.environ.get("OPENBLAS_CORETYPE"):
        print(f"  note: OPENBLAS_CORETYPE={os.environ['OPENBLAS_CORETYPE']} is set (slower numpy kernels)")

    t2, spe = monitor.statistics(test)
    ref_t2, ref_spe = reference_statistics(test, *model)
    assert np.allclose(t2, ref_t2) and np.allclose(spe, ref_spe), "results differ from the reference"

    ours, ref = best_times([lambda: monitor.statistics(test),
                            lambda: reference_statistics(test, *model)], args.repeat)
    FOUND.update(batch=args.n / ours, ratio=ours / ref)
    print("T² + SPE (batch)")
    print(f"  numpy reference                       : {rate(args.n, ref)}")
    print(f"  PCAMonitor.statistics                 : {rate(args.n, ours)}   ratio to reference "
          f"{ours / ref:.2f}× (goal <= 2)")
    alarms = best_time(lambda: monitor.alarms(test), args.repeat)
    print(f"  PCAMonitor.alarms (DataFrame)         : {rate(args.n, alarms)}   ratio {alarms / ref:.2f}×")

    def ours_with_contributions():
        monitor.statistics(test)
        monitor.contributions(test, "t2", "paper")
        monitor.contributions(test, "spe", "paper")

    def reference_with_contributions():
        reference_statistics(test, *model)
        reference_contributions(test, *model)

    ours_c, ref_c = best_times([ours_with_contributions, reference_with_contributions],
                               max(1, args.repeat - 2))
    print("T² + SPE + both contributions (Eq. 12, Eq. 13)")
    print(f"  numpy reference                       : {rate(args.n, ref_c)}")
    print(f"  PCAMonitor                            : {rate(args.n, ours_c)}   ratio to reference "
          f"{ours_c / ref_c:.2f}×")
    rbc = best_time(lambda: monitor.contributions(test, "spe", "rbc"), max(1, args.repeat - 2))
    print(f"  PCAMonitor RBC to SPE alone           : {rate(args.n, rbc)}")

    bench_kernels(monitor, test, args)
    print(f"  ({time.perf_counter() - started:.1f} s so far)")
    if args.skip_others:
        print("Other libraries: skipped (--skip-others)")
    else:
        bench_others(monitor, train, test, args)
    bench_online(monitor, model, test, args)
    print(f"  (total {time.perf_counter() - started:.1f} s)")
    fused = (f"; fused kernel T² + SPE {FOUND['fused'] / 1e6:.0f} M samples/s (goal >= 60 M: {met(FOUND['fused'] >= 60e6)}), "
             f"with both RBC contributions {FOUND['fused_rbc'] / 1e6:.0f} M/s (goal >= 10 M: "
             f"{met(FOUND['fused_rbc'] >= 10e6)})" if "fused" in FOUND else "; numba absent: no fused kernels")
    print(f"summary: PCAMonitor.statistics on {args.n:,} x {args.m} {FOUND['batch'] / 1e6:.0f} M samples/s, "
          f"{FOUND['ratio']:.2f}x the time of a plain numpy reference (goal <= 2: {met(FOUND['ratio'] <= 2)}){fused}; "
          f"score_one {FOUND['online'] * 1e6:.2f} µs per sample (goal <= 2 µs: {met(FOUND['online'] <= 2e-6)})")


def bench_kernels(monitor, test, args):
    """The fused kernels against the numpy path chunked into a preallocated buffer."""
    args_k = (test, monitor._mean, monitor._inv_scale, monitor._loadings_t, monitor._inv_eigenvalues, True)
    weights = (kernels.rbc_weights(monitor._loadings_t, monitor._inv_eigenvalues, "t2"),
               kernels.rbc_weights(monitor._loadings_t, monitor._inv_eigenvalues, "spe"))
    compiled = kernels.numba_kernels()
    print("Fused kernels, same process")
    with one_blas_thread():
        numpy_stats, numpy_all = best_times([lambda: kernels.fused_numpy(*args_k),
                                             lambda: kernels.fused_numpy(*args_k, True, *weights)], args.repeat)
    print(f"  numpy chunked T² + SPE, 1 BLAS thread : {rate(args.n, numpy_stats)}")
    print(f"  numpy chunked T² + SPE + both RBC     : {rate(args.n, numpy_all)}")
    if compiled is None:
        print("  numba: not installed (pip install 'quadfdd[speed]'): PCAMonitor uses the numpy path")
        return
    compiled.fused(test[:10], *args_k[1:], True, *weights)  # compiled (or loaded from the cache) first
    orthonormal = monitor._orthonormal  # a PCA's loadings: the one-pass T² + SPE (what PCAMonitor runs)
    ours_two, ours_stats, ours_all = best_times([lambda: compiled.fused(*args_k, True, None, None),
                                                 lambda: compiled.fused(*args_k, True, None, None, orthonormal),
                                                 lambda: compiled.fused(*args_k, True, *weights)], args.repeat)
    FOUND.update(fused=args.n / ours_stats, fused_rbc=args.n / ours_all)
    ref = kernels.fused_numpy(*args_k, True, *weights)
    worst = max(float(np.max(np.abs(a - b) / np.maximum(np.abs(b).max(), 1e-300)))
                for a, b in zip(compiled.fused(*args_k, True, *weights), ref))
    worst_one = max(float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))
                    for a, b in zip(compiled.fused(*args_k, True, None, None, orthonormal)[:2], ref[:2]))
    print(f"  numba fused T² + SPE, two passes      : {rate(args.n, ours_two)}   "
          f"{numpy_stats / ours_two:.1f}× numpy chunked (the residual stored, any loadings)")
    print(f"  numba fused T² + SPE, one pass        : {rate(args.n, ours_stats)}   "
          f"{numpy_stats / ours_stats:.1f}× numpy chunked (goal >= 60 M/s: {met(args.n / ours_stats >= 60e6)}); "
          f"orthonormal loadings: {orthonormal}; largest relative difference per sample {worst_one:.1e}")
    print(f"  numba fused T² + SPE + both RBC       : {rate(args.n, ours_all)}   "
          f"{numpy_all / ours_all:.1f}× numpy chunked (goal >= 10 M/s: {met(args.n / ours_all >= 10e6)}); "
          f"largest difference {worst:.1e}; load average {os.getloadavg()[0]:.1f}")
    p = np.ascontiguousarray(monitor._loadings)
    rows = test[: args.online]
    one = [kernels.score_one_numpy, compiled.score_one]
    one[1](rows[0], monitor._mean, monitor._inv_scale, p, monitor._inv_eigenvalues, True)
    per = []
    for f in one:
        start = time.perf_counter()
        for row in rows:
            f(row, monitor._mean, monitor._inv_scale, p, monitor._inv_eigenvalues, True)
        per.append((time.perf_counter() - start) / len(rows))
    print(f"  one sample: tuned numpy {per[0] * 1e6:.2f} µs, numba {per[1] * 1e6:.2f} µs (goal <= 2: {met(per[1] <= 2e-6)})")


def bench_others(monitor, train, test, args):
    print("Other libraries (T² and SPE of new samples; ratio = their time per sample / ours)")
    part = test[: args.others_n]
    ours_part = best_time(lambda: monitor.statistics(part), args.repeat) / len(part)
    print(f"  PCAMonitor.statistics      n={len(part):>9,}: {rate(1, ours_part)}")
    for bench in (bench_process_improve, bench_erdogant):
        try:
            per_sample = bench(train, part, args.components, args.repeat, args.erdogant_n)
        except Exception as exc:  # a third-party failure must not hide our numbers
            print(f"  {bench.__name__[6:]}: failed ({type(exc).__name__}: {exc})")
            continue
        if per_sample:
            print(f"    ratio to PCAMonitor: {per_sample / ours_part:.1f}×")



def bench_online(monitor, model, test, args):
    rows = test[: args.online]

    def ours():
        for row in rows:
            monitor.score_one(row)

    def reference():
        for row in rows:
            reference_one(row, *model)

    online, online_ref = (t / len(rows) for t in best_times([ours, reference], args.repeat))
    FOUND["online"] = online
    print("Online, one sample at a time")
    print(f"  PCAMonitor.score_one                  : {1e6 * online:6.2f} µs/sample (goals <= 20 and <= 2: "
          f"{met(online <= 2e-6)}); load average {os.getloadavg()[0]:.1f}")
    print(f"  plain numpy per sample                : {1e6 * online_ref:6.2f} µs/sample   "
          f"ratio {online / online_ref:.2f}×")


if __name__ == "__main__":
    main()
