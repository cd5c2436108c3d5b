"""quadfdd: hybrid-model, double-granularity fault detection and diagnosis for multirotors.

The front door: the names a user starts from, loaded on first use (a module ``__getattr__``), so that
``import quadfdd`` and the command line's start do not load numpy, pandas or the models::

    from quadfdd import DoubleGranularityFDD, FlightFDD, LiveMonitor, PCAMonitor, read_log, simulate, make_dataset

Each name is the object of the module that defines it (listed in ``_EXPORTS``); every step of the
data flow imports only ``__version__`` from here, never the names below.
"""

__version__ = "0.1.0"

#: public name -> the module that defines it
_EXPORTS = {
    "DoubleGranularityFDD": "quadfdd.runs.pipeline",
    "FlightFDD": "quadfdd.flight.model",
    "LiveMonitor": "quadfdd.flight.live",
    "PCAMonitor": "quadfdd.monitoring.pca",
    "read_log": "quadfdd.logs.read",
    "simulate": "quadfdd.plant.simulate",
    "make_dataset": "quadfdd.plant.experiment",
}

__all__ = ["__version__", *sorted(_EXPORTS)]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'quadfdd' has no attribute {name!r}")
    import importlib  # here, not at the top: `import quadfdd` loads nothing but this file

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
