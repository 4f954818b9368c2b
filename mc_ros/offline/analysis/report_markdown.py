"""``report.md`` of ``mc_analyze --report``: the recording, a summary table with the three
theories side by side (the paper's mean-field theory, the population theory, the stochastic
ensemble), and per segment what was observed (class, slips, statistics) and what each theory
predicts, with its agreement note. The figures are drawn by
:mod:`mc_ros.offline.analysis.report`.
"""

from __future__ import annotations

from collections.abc import Sequence

from mc_ros.offline.analysis.segments import Analysis, Segment
from mc_ros.offline.formatting import fmt_number

__all__ = ["markdown"]


def _fmt(v, scale=1.0, digits=4) -> str:
    """A table cell: ``v * scale`` to ``digits`` digits, an en dash for None."""
    return fmt_number(v, scale, digits, missing="–")


def _yes_no(v: bool | None) -> str:
    return "yes" if v else ("no" if v is False else "–")


def _header(a: Analysis) -> list[str]:
    rec = a.recording
    lines = [f"# Analysis of `{rec.path or 'arrays'}`", ""]
    lines.append(
        f"- model: {rec.model or 'unknown'}; seed: {rec.seed}; duration "
        f"{rec.duration:.3f} s; {rec.messages} messages"
    )
    lines.append(f"- start parameters from: {rec.parameter_source}")
    if rec.truncated:
        lines.append(f"- **truncated recording**: {rec.recovery}")
    if rec.unknown_topics:
        lines.append(f"- ignored topics: {', '.join(rec.unknown_topics)}")
    if rec.missing_roles:
        lines.append(f"- missing topics: {', '.join(rec.missing_roles)}")
    ens = a.ensemble
    if ens.get("enabled"):
        lines.append(
            f"- stochastic ensemble: {ens['runs_per_segment']} kernel runs per "
            f"segment, {ens['wall_time_s']:.2f} s of wall time (budget "
            f"{ens['budget_s']:g} s{'' if ens['complete'] else ', ran out'})"
        )
    for w in a.warnings:
        lines.append(f"- warning: {w}")
    return lines


def _summary(a: Analysis) -> list[str]:
    """The table: observed beside the three theories."""
    lines = [
        "",
        "Observed (recording) beside three predictions: the paper's mean-field theory "
        "(phase, limit cycle), the population theory (its large-N limit of the kernel) and "
        "an ensemble of the stochastic kernel at the segment's parameters. Rules: "
        "docs/analysis.md.",
        "",
        "| seg | t [s] | changed | observed | f [Hz] | slips [Hz] | A(x_c) [nm] | phase | "
        "Hopf dist. [µm/s] | f_lc [Hz] | A_lc [nm] | agrees | population phase | "
        "traction [pN] | agrees | ensemble classes | slips [Hz] | agrees |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for seg in a.segments:
        x = seg.stats.get("x_c")
        pred = seg.predicted or {}
        lc = pred.get("limit_cycle") or {}
        pop = seg.predicted_population or {}
        fp = pop.get("fixed_point") or {}
        ens = seg.predicted_stochastic or {}
        ens_f = (ens.get("slip_frequency_hz") or {}).get("mean")
        classes = ", ".join(f"{c} {n}" for c, n in (ens.get("classes") or {}).items()) or "–"
        changed = (
            ", ".join(
                (["reset"] if seg.reset else []) + [f"{k}={v:g}" for k, v in seg.changed.items()]
            )
            or "start"
        )
        sl = seg.slips
        lines.append(
            f"| {seg.index} | {seg.start:.3f}–{seg.end:.3f} | {changed} | "
            f"{seg.observed_class or '–'} | {_fmt(x.frequency_hz if x else None)} | "
            f"{_fmt(sl.frequency_hz if sl else None, 1, 3)} | "
            f"{_fmt(x.amplitude if x else None, 1e9)} | {pred.get('phase', '–')} | "
            f"{_fmt(pred.get('hopf_distance_v_u'), 1e6, 3)} | {_fmt(lc.get('frequency_hz'))} | "
            f"{_fmt(lc.get('amplitude_x_c'), 1e9)} | {_yes_no(seg.agrees)} | "
            f"{pop.get('phase', '–')} | {_fmt(fp.get('traction'), 1e12, 3)} | "
            f"{_yes_no(seg.agrees_population)} | {classes} | {_fmt(ens_f, 1, 3)} | "
            f"{_yes_no(seg.agrees_stochastic)} |"
        )
    return lines


def _theories(seg: Segment) -> list[str]:
    """The three predictions of a segment, each with its agreement note."""
    lines = []
    pred = seg.predicted or {}
    if pred:
        note = seg.agreement.get("note") or seg.agrees
        lines.append(
            f"Predicted: phase **{pred.get('phase')}**, mean-field "
            f"{pred.get('mean_field_class')}; agreement: {note}."
        )
        lines.append("")
        pop = seg.predicted_population
        head = f"phase **{pop.get('phase')}**" if pop else "not available"
        lines.append(
            f"Population theory: {head}; agreement "
            f"({_yes_no(seg.agrees_population)}): "
            f"{seg.agreement_population.get('note')}."
        )
        lines += _population_tests(seg)
        lines.append("")
        ens = seg.predicted_stochastic
        head = (
            f"{ens['runs_finished']} of {ens['runs']} runs of {ens['duration_s']:.3g} s in "
            f"{ens['wall_time_s']:.2f} s"
            if ens
            else "not run"
        )
        lines.append(
            f"Stochastic ensemble: {head}; agreement "
            f"({_yes_no(seg.agrees_stochastic)}): "
            f"{seg.agreement_stochastic.get('note')}."
        )
    return lines


def _population_tests(seg: Segment) -> list[str]:
    """The population verdict's tests (``agreement_population.tests``) as a table, and the
    LNA's standard errors (``predicted_population.noise``)."""
    tests = seg.agreement_population.get("tests") or {}
    if not tests:
        return []
    lines = [
        "",
        f"Population tests (Holm, family-wise {100 * seg.agreement_population['family_alpha']:g}"
        f" %, the class check {100 * seg.agreement_population['class_alpha']:g} % of it):",
        "",
        "| test | observed | predicted | allowance | SE | p | ok |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, v in tests.items():
        scale = 1e12 if "traction" in name and not name.startswith("spectrum") else 1.0
        se = v.get("standard_error", v.get("standard_error_log"))
        se_scale = scale if "standard_error" in v else 1.0
        lines.append(
            f"| {name} | {_fmt(v.get('observed'), scale)} | {_fmt(v.get('predicted'), scale)} | "
            f"{_fmt(v.get('allowance'), scale if name.startswith('mean') else 1.0)} | "
            f"{_fmt(se, se_scale)} | {_fmt(v['p_value'], 1, 3)} | {_yes_no(v['ok'])} |"
        )
    return lines


def _slips(seg: Segment) -> list[str]:
    sl = seg.slips
    if sl is None:
        return ["Slips: no traction (nor n_c and x_c) recorded."]
    if not sl.count:
        return ["Slips: none detected."]
    return [
        f"Slips: {sl.count} ({sl.frequency_hz:.3g} Hz, period CV {_fmt(sl.period_cv, 1, 2)}); "
        f"mean peak {_fmt(sl.mean_peak, 1e12, 3)} pN, mean drop "
        f"{_fmt(sl.mean_drop, 1e12, 3)} pN, loading rate "
        f"{_fmt(sl.loading_rate, 1e12, 3)} pN/s."
    ]


def _segment(seg: Segment, sj: dict, figs: dict) -> list[str]:
    lines = [f"## Segment {seg.index}: {seg.start:.3f}–{seg.end:.3f} s", ""]
    lines.append(f"Transient discarded: {seg.transient_s:.3f} s; {seg.samples} samples analysed.")
    lines.append("")
    lines.append(f"Observed: **{seg.observed_class}** — {seg.evidence.get('reason', '')}.")
    lines += ["", *_slips(seg), "", *_theories(seg)]
    lines += [
        "",
        "| signal | mean | std | f [Hz] | prominence | amplitude | decay [s] | drift [/s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for role, s in sj["observed"]["signals"].items():
        if s is None:
            lines.append(f"| {role} | – | – | – | – | – | – | – |")
            continue
        lines.append(
            "| "
            + " | ".join(
                [role]
                + [
                    _fmt(s[k])
                    for k in (
                        "mean",
                        "std",
                        "frequency_hz",
                        "prominence",
                        "amplitude",
                        "decay_time_s",
                        "drift_per_s",
                    )
                ]
            )
            + " |"
        )
    lines.append("")
    for key in ("traction", "comparison", "portrait", "spectrum"):
        name = figs.get(seg.index, {}).get(key)
        if name:
            lines += [f"![{key}]({name})", ""]
    return lines


def markdown(
    a: Analysis, figs: dict, diagrams: list[str], timeseries: str, diagram_notes: Sequence[str] = ()
) -> str:
    """The text of ``report.md``."""
    doc = a.to_json()
    lines = _header(a) + _summary(a)
    lines += ["", f"![time series]({timeseries})", ""]
    for name in diagrams:
        lines += [f"![phase diagram]({name})", ""]
    lines += [f"({n})" for n in diagram_notes] + ([""] if diagram_notes else [])
    for seg, sj in zip(a.segments, doc["segments"]):
        lines += _segment(seg, sj, figs)
    lines += ["Machine-readable: [analysis.json](analysis.json)", ""]
    return "\n".join(lines)
