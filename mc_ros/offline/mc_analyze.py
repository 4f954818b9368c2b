"""``mc_analyze PATH``: offline stability analysis of a recorded session.

Also ``python -m mc_ros.offline.mc_analyze`` and ``ros2 run mc_ros mc_analyze``. PATH is a bag
directory or a bare ``.mcap`` file (ours, or any ROS 2 MCAP with the same topics and types). The
session is cut at every change of a model parameter recorded on ``/parameter_events``; for each
segment the observed behaviour (statistics of n_m, n_c, x_c, y, traction, the slips of the
traction and a class) is printed beside three predictions: the paper's mean-field theory, the
population theory (``mc_ros.core.population``, when installed) and an ensemble of the
stochastic kernel at the segment's parameters (``--ensemble-budget``, ``--no-ensemble``).
``--json`` prints one JSON document, ``--report DIR`` writes figures and a Markdown report.
Rules and schema: docs/analysis.md.

Exit status: 0 done, 2 bad input (missing path, empty file, not an MCAP, no bag, no x_c topic,
bad options) with one line on stderr. No rclpy import.
"""

from __future__ import annotations

import argparse
import json
import shlex
import signal
import sys

from mc_ros.core.params import load_params, parse_overrides
from mc_ros.offline.formatting import fmt_number as _fmt
from mc_ros.util.cli import console_main
from mc_ros.util.cli_types import OneLineParser, add_parameter_options

EXIT_INPUT = 2

__all__ = ["main", "build_parser", "format_table"]


def build_parser() -> argparse.ArgumentParser:
    ap = OneLineParser(
        prog="mc_analyze",
        description="Segment a recorded mc_ros session at its parameter changes and compare, "
        "for each segment, the observed behaviour with the predictions of the theories (the "
        "paper's mean field and the population model) and of an ensemble of stochastic-kernel "
        "runs at the segment's parameters.",
        epilog="example: mc_analyze sim_node_2025_01_31-12_00_00 --report out/ "
        "--topic traction=/fa1/traction",
    )
    ap.add_argument("path", help="bag directory or .mcap file")
    ap.add_argument("--json", action="store_true", help="print one JSON document to stdout")
    ap.add_argument("--report", metavar="DIR", help="write PNG figures and report.md into DIR")
    ap.add_argument(
        "--topic",
        action="append",
        default=[],
        metavar="ROLE=NAME",
        help="topic of a signal (n_m, n_c, x_c, y, traction, "
        "substrate_displacement), e.g. traction=/fa1/traction; repeatable",
    )
    add_parameter_options(ap, "start parameters (replacing the recorded ones)")
    ap.add_argument(
        "--node",
        metavar="NAME",
        help="take parameter changes from this node (default: the recorded sim_node)",
    )
    ap.add_argument(
        "--transient",
        default="auto",
        metavar="SECONDS|auto",
        help="settling time discarded at the start of each segment (default "
        "auto: 3 / slowest linear rate, within [0.5 s, max fraction])",
    )
    ap.add_argument(
        "--transient-max-fraction",
        type=float,
        default=0.3,
        metavar="F",
        help="auto transient at most this fraction of the segment (default 0.3)",
    )
    ap.add_argument(
        "--no-limit-cycle",
        action="store_true",
        help="skip the mean-field ODE (linear prediction only; faster)",
    )
    ap.add_argument(
        "--no-predict", action="store_true", help="observed statistics only, no prediction"
    )
    ap.add_argument(
        "--no-ensemble",
        action="store_true",
        help="skip the ensemble of stochastic-kernel runs (predicted_stochastic)",
    )
    ap.add_argument(
        "--ensemble-budget",
        type=float,
        default=10.0,
        metavar="SECONDS",
        help="wall-clock budget of the stochastic ensembles of all segments "
        "together (default 10 s); what finishes is reported",
    )
    ap.add_argument(
        "--ensemble-runs",
        type=int,
        default=8,
        metavar="N",
        help="kernel runs per segment (default 8, at least 4)",
    )
    return ap


def format_table(doc: dict) -> str:
    """The terminal table of an analysis document (``Analysis.to_json()``)."""
    head = [
        "seg",
        "t [s]",
        "changed",
        "observed",
        "f [Hz]",
        "slips [Hz]",
        "A x_c [nm]",
        "decay [s]",
        "phase",
        "f_lc [Hz]",
        "A_lc [nm]",
        "agrees",
        "pop. phase",
        "pop. agrees",
        "ensemble",
        "ens. agrees",
    ]
    rows = [_row(s) for s in doc["segments"]]
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head)
    ]
    out = ["  ".join(h.ljust(w) for h, w in zip(head, widths)), "  ".join("-" * w for w in widths)]
    out += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    rec = doc["recording"]
    info = (
        f"{rec['path']}: {rec.get('model') or 'unknown model'}, {rec['duration_s']:.2f} s, "
        f"start parameters from {doc['parameter_source']}"
    )
    legend = (
        "phase/agrees: the paper's mean-field theory; pop.: the population theory; "
        "ensemble: the stochastic kernel's runs at the same parameters (majority class)"
    )
    notes = _notes(doc)
    return "\n".join([info, ""] + out + ["", legend] + ([""] + notes if notes else []))


def _yes_no(v: bool | None) -> str:
    return "-" if v is None else ("yes" if v else "NO")


def _row(s: dict) -> list[str]:
    """One table row of a segment's document."""
    x = s["observed"]["signals"].get("x_c") or {}
    slips = s["observed"].get("slips") or {}
    pred = s["predicted"] or {}
    lc = pred.get("limit_cycle") or {}
    pop = s.get("predicted_population") or {}
    ens = s.get("predicted_stochastic") or {}
    changed = (
        ",".join(
            (["reset"] if s.get("reset") else []) + [f"{k}={v:g}" for k, v in s["changed"].items()]
        )
        or "start"
    )
    return [
        str(s["index"]),
        f"{s['start']:.2f}-{s['end']:.2f}",
        changed,
        s["observed"]["class"] or "-",
        _fmt(x.get("frequency_hz")),
        _fmt(slips.get("frequency_hz"), 1, 3),
        _fmt(x.get("amplitude"), 1e9),
        _fmt(x.get("decay_time_s"), 1, 3),
        pred.get("phase", "-"),
        _fmt(lc.get("frequency_hz")),
        _fmt(lc.get("amplitude_x_c"), 1e9),
        _yes_no(s["agrees"]),
        pop.get("phase") or "-",
        _yes_no(s.get("agrees_population")),
        ens.get("majority_class") or "-",
        _yes_no(s.get("agrees_stochastic")),
    ]


def _notes(doc: dict) -> list[str]:
    """The agreement notes worth a line: disagreements, inconclusive segments, a theory that
    could not judge a segment, and (once) a theory not available and the ensemble's cost."""
    notes = []
    pop_missing = not (doc.get("population_theory") or {}).get("available", True)
    ens = doc.get("ensemble") or {}
    for s in doc["segments"]:
        if s["predicted"] is None:
            continue  # --no-predict: no theory at all
        for key, name, off in (
            ("agreement", "mean field", False),
            ("agreement_population", "population", pop_missing),
            ("agreement_stochastic", "ensemble", not ens.get("enabled")),
        ):
            note = (s.get(key) or {}).get("note")
            verdict = s.get(key.replace("agreement", "agrees"))
            if not note or off:
                continue
            if (
                verdict is False
                or note.startswith("inconclusive")
                or (key != "agreement" and verdict is None)
            ):
                notes.append(f"segment {s['index']} ({name}): {note}")
    if pop_missing and any(s["predicted"] is not None for s in doc["segments"]):
        notes.append(
            "population theory: not available "
            f"({doc['population_theory']['module']} is not installed)"
        )
    if ens.get("enabled"):
        notes.append(
            f"stochastic ensemble: {ens['runs_per_segment']} runs per segment, "
            f"{ens['wall_time_s']:.2f} s of the {ens['budget_s']:g} s budget"
            + ("" if ens["complete"] else " (ran out: partial ensembles)")
        )
    return notes


def _die(msg: str) -> int:
    print(f"mc_analyze: error: {msg}", file=sys.stderr)
    return EXIT_INPUT


@console_main("mc_analyze")
def main(argv: list[str] | None = None) -> int:
    signal.signal(signal.SIGINT, signal.default_int_handler)
    args = build_parser().parse_args(argv)
    from mc_ros.offline.analysis import Rule, analyze, load_recording

    remap = {}
    for item in args.topic:
        role, eq, name = item.partition("=")
        if not eq or not role or not name:
            return _die(f"--topic {item!r}: expected ROLE=NAME (e.g. traction=/fa1/traction)")
        remap[role.strip()] = name.strip()
    params = load_params(args.params_file)[0] if args.params_file else None
    overrides = parse_overrides(args.param) if args.param else None
    transient: float | str = "auto"
    if args.transient != "auto":
        try:
            transient = float(args.transient)
            if not transient >= 0:
                raise ValueError
        except ValueError:
            return _die(f"--transient {args.transient!r}: expected seconds >= 0 or 'auto'")
    if not 0 <= args.transient_max_fraction < 1:
        return _die("--transient-max-fraction must be in [0, 1)")
    if not args.ensemble_budget >= 0:
        return _die(f"--ensemble-budget {args.ensemble_budget!r}: expected seconds >= 0")
    if args.ensemble_runs < 4:
        return _die(f"--ensemble-runs {args.ensemble_runs}: at least 4 runs")
    rule = Rule(transient=transient, transient_max_fraction=args.transient_max_fraction)
    try:
        rec = load_recording(
            args.path, topics=remap, params=params, overrides=overrides, node=args.node
        )
    except OSError as exc:
        return _die(f"{args.path!r}: {exc.strerror or exc}")
    if rec.truncated:
        repair = f"mc_repair {shlex.quote(str(rec.path))} OUT"
        print(
            f"mc_analyze: warning: {rec.recovery}; `{repair}` rewrites what was recovered "
            "into a valid bag that other tools (mcap, rosbags, ros2 bag) open",
            file=sys.stderr,
        )
    result = analyze(
        rec,
        rule=rule,
        predict_=not args.no_predict,
        limit_cycle=not args.no_limit_cycle,
        keep_data=bool(args.report),
        ensemble=not args.no_ensemble,
        ensemble_budget_s=args.ensemble_budget,
        ensemble_runs=args.ensemble_runs,
    )
    doc = result.to_json()
    if args.report:
        from mc_ros.offline.analysis.report import write_report

        try:
            md = write_report(result, args.report)
        except OSError as exc:
            return _die(f"cannot write the report to {args.report!r}: {exc.strerror or exc}")
        doc = result.to_json()
        if not args.json:
            print(f"report: {md}")
    if args.json:
        print(json.dumps(doc, indent=1, allow_nan=False))
    else:
        print(format_table(doc))
        for w in doc["warnings"]:
            print(f"warning: {w}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
