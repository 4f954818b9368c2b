"""Offline analysis of recorded sessions (``mc_analyze``), usable from notebooks. No rclpy.

>>> from mc_ros.offline.analysis import load_recording, analyze    # doctest: +SKIP
>>> rec = load_recording("sim_node_2025_01_31-12_00_00")           # bag dir or .mcap
>>> a = rec.arrays()                                               # {"t", "x_c", ...} numpy
>>> result = analyze(rec)                                          # or analyze(path)
>>> [(s.start, s.end, s.observed_class, s.agrees) for s in result.segments]
>>> result.to_json()                                               # the --json document
>>> from mc_ros.offline.analysis import recording_from_arrays, signal_stats
>>> analyze(recording_from_arrays(t, {"x_c": x}, params=p))        # arrays directly

See docs/analysis.md for the rules and the JSON schema. Modules: ``inputs`` (the recording as
arrays), ``signals`` (per-signal statistics), ``slips`` (the load-and-fail slips of the
traction), ``classify`` (the classification rule), ``prediction`` (the mean-field
prediction), ``population`` (the population model's prediction and verdict),
``fluctuations`` (its linear-noise approximation for a segment) and ``spectral_tests``
(the verdict's tests of the standard deviations and the spectrum), ``ensemble`` (the
stochastic kernel's ensemble), ``observe`` (segmentation, the transient and what a stretch
shows: statistics, slips, class; used by ``segments`` and ``ensemble``), ``segments``
(:func:`analyze`), ``report`` and ``report_markdown`` (figures and Markdown, matplotlib).
``analyze``, ``load_recording`` and ``recording_from_arrays`` are also at the front door
(``import mc_ros``).
"""

from typing import TYPE_CHECKING

from mc_ros.util.lazy import lazy_exports

#: name -> the submodule that defines it, imported on first use (PEP 562): the
#: simulators, scipy and the theories load only when used.
_EXPORTS: dict[str, str] = {
    "CLASSES": "classify",
    "Rule": "classify",
    "classify_signals": "classify",
    "expected_classes": "classify",
    "ROLES": "inputs",
    "Change": "inputs",
    "Recording": "inputs",
    "RecordingInputError": "inputs",
    "Signal": "inputs",
    "load_recording": "inputs",
    "recording_from_arrays": "inputs",
    "predict": "prediction",
    "Analysis": "segments",
    "Segment": "segments",
    "analyze": "segments",
    "segment_bounds": "segments",
    "transient_duration": "segments",
    "SignalStats": "signals",
    "signal_stats": "signals",
    "Slips": "slips",
    "detect_slips": "slips",
}

if TYPE_CHECKING:
    from mc_ros.offline.analysis.classify import CLASSES, Rule, classify_signals, expected_classes
    from mc_ros.offline.analysis.inputs import (
        ROLES,
        Change,
        Recording,
        RecordingInputError,
        Signal,
        load_recording,
        recording_from_arrays,
    )
    from mc_ros.offline.analysis.prediction import predict
    from mc_ros.offline.analysis.segments import (
        Analysis,
        Segment,
        analyze,
        segment_bounds,
        transient_duration,
    )
    from mc_ros.offline.analysis.signals import SignalStats, signal_stats
    from mc_ros.offline.analysis.slips import Slips, detect_slips

__all__ = [
    "analyze",
    "Analysis",
    "Segment",
    "Rule",
    "CLASSES",
    "classify_signals",
    "predict",
    "expected_classes",
    "segment_bounds",
    "transient_duration",
    "load_recording",
    "recording_from_arrays",
    "Recording",
    "Signal",
    "Change",
    "RecordingInputError",
    "ROLES",
    "signal_stats",
    "SignalStats",
    "Slips",
    "detect_slips",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, __all__)
