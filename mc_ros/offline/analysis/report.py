"""``mc_analyze --report DIR``: PNG figures and a Markdown report (matplotlib, Agg backend).

Figures: ``timeseries.png`` (all signals, segment boundaries, discarded transients shaded,
the detected slips marked on the traction), per segment ``segment_<i>_traction.png`` (the
traction with its slips: load peaks and drops marked), ``segment_<i>_portrait.png``
(n_m against x_c, as Fig. 3b of the paper, with the
mean-field trajectory of the segment's parameters), ``segment_<i>_spectrum.png`` (Welch
spectrum of x_c, observed peak and predicted frequencies marked),
``segment_<i>_comparison.png`` (the recorded x_c beside the mean-field x_c over the same
time span, same scale) and ``phase_diagram.png`` (every segment's point on the N_c-v_u phase
diagram of the linear analysis, with the population theory's phase boundaries beside the
paper's when that theory provides a phase grid). ``report.md`` links them and shows the three
theories side by side; ``analysis.json`` is the ``--json`` document.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from mc_ros.core.labels import ObservedClass
from mc_ros.core.params import Params
from mc_ros.offline import plots
from mc_ros.offline.analysis.population import population_phase_grid_cached
from mc_ros.offline.analysis.prediction import mean_field_reference
from mc_ros.offline.analysis.report_markdown import markdown
from mc_ros.offline.analysis.segments import Analysis, Segment
from mc_ros.offline.analysis.signals import welch_psd

__all__ = ["write_report", "mean_field_reference"]

_LABELS = {
    "x_c": ("x_c", "nm", 1e9),
    "y": ("y", "nm", 1e9),
    "n_m": ("n_m", "", 1.0),
    "n_c": ("n_c", "", 1.0),
    "traction": ("traction", "pN", 1e12),
}
_CLASS_COLOURS = {
    ObservedClass.STEADY: "#440154",
    ObservedClass.NOISY_STEADY: "#5b7fa8",
    ObservedClass.DECAYING_OSCILLATION: "#33638D",
    ObservedClass.SUSTAINED_OSCILLATION: "#29AF7F",
    ObservedClass.RUNAWAY: "#d9a600",
    ObservedClass.LOAD_AND_FAIL: "#c0392b",
    None: "#999999",
}
_MAX_PLOT = 20000


def _save(fig, out: Path, name: str) -> str:
    """Lay out, write ``out/name`` (PNG, 110 dpi), close the figure; returns ``name``."""
    plots.save(fig, out / name, dpi=110)
    return name


def _decimate(t: np.ndarray, v: np.ndarray, n: int = _MAX_PLOT):
    """Min/max decimation for plotting long series (keeps the envelope)."""
    if t.size <= n:
        return t, v
    k = int(math.ceil(t.size / (n // 2)))
    m = (t.size // k) * k
    tt = t[:m].reshape(-1, k)
    vv = v[:m].reshape(-1, k)
    imin, imax = vv.argmin(axis=1), vv.argmax(axis=1)
    r = np.arange(vv.shape[0])
    first = np.minimum(imin, imax)
    second = np.maximum(imin, imax)
    ts = np.stack([tt[r, first], tt[r, second]], axis=1).ravel()
    vs = np.stack([vv[r, first], vv[r, second]], axis=1).ravel()
    return ts, vs


def _window(seg: Segment) -> float:
    x = seg.stats.get("x_c")
    f = x.frequency_hz if x else None
    lc = (seg.predicted or {}).get("limit_cycle") or {}
    f = lc.get("frequency_hz") or f
    span = 5.0 / f if f else 2.0
    avail = (
        float(seg.data["t"][-1] - seg.data["t"][0])
        if seg.data.get("t", np.empty(0)).size > 1
        else span
    )
    return float(min(max(span, 0.5), 10.0, max(avail, 0.1)))


def _timeseries(a: Analysis, out: Path, plt) -> str:
    rec = a.recording
    roles = [r for r in ("x_c", "y", "n_m", "n_c", "traction") if r in rec.signals]
    fig, axes = plt.subplots(
        len(roles), 1, figsize=(10, 1.7 * len(roles) + 0.8), sharex=True, squeeze=False
    )
    for ax, role in zip(axes[:, 0], roles):
        s = rec.signals[role]
        name, unit, scale = _LABELS[role]
        t, v = _decimate(s.t, s.values * scale)
        ax.plot(t, v, lw=0.6, color="k")
        ax.set_ylabel(f"{name} [{unit}]" if unit else name)
        if role == "traction":
            _mark_slips(ax, a.segments, s.t, s.values * scale)
        for seg in a.segments:
            ax.axvspan(seg.start, seg.analysed_from, color="0.85", lw=0)
            ax.axvline(seg.start, color="C3", lw=0.8, ls="--")
    top = axes[0, 0]
    for seg in a.segments:
        top.text(
            0.5 * (seg.start + seg.end),
            1.02,
            f"{seg.index}: {seg.observed_class or '?'}",
            transform=top.get_xaxis_transform(),
            ha="center",
            va="bottom",
            fontsize=7,
            color=_CLASS_COLOURS.get(seg.observed_class, "k"),
        )
    axes[-1, 0].set_xlabel("t [s from the start of the recording]")
    fig.suptitle(
        f"{Path(rec.path).name if rec.path else 'arrays'}"
        f"{' (' + rec.model + ')' if rec.model else ''}: segments (dashed), "
        "discarded transients (grey)",
        fontsize=9,
    )
    return _save(fig, out, "timeseries.png")


def _mark_slips(ax, segments, t: np.ndarray, v: np.ndarray, limit: int = 5000) -> None:
    """Red triangles at the detected slips (at most ``limit`` of them, evenly picked)."""
    times = np.concatenate(
        [seg.slips.times for seg in segments if seg.slips is not None] or [np.empty(0)]
    )
    if times.size == 0 or t.size == 0:
        return
    if times.size > limit:
        times = times[np.linspace(0, times.size - 1, limit).astype(int)]
    i = np.clip(np.searchsorted(t, times) - 1, 0, t.size - 1)  # the sample before the drop
    ax.plot(times, v[i], "v", color="C3", ms=4, mew=0, label=f"slips ({times.size})")
    ax.legend(fontsize=7, loc="lower right")


def _traction(seg: Segment, out: Path, plt) -> str | None:
    """The segment's traction (the last 30 s at most) with its slips marked."""
    d = seg.data
    sl = seg.slips
    if "traction" not in d or d["traction"].size != d["t"].size or d["t"].size < 2:
        return None
    t, v = d["t"], d["traction"] * 1e12
    m = t >= t[-1] - 30.0
    fig, ax = plt.subplots(figsize=(10, 3.2))
    ax.plot(*_decimate(t[m], v[m]), lw=0.7, color="k", label="traction")
    if sl is not None and sl.count:
        peak, drop = sl.mean_peak, sl.mean_drop
        assert peak is not None and drop is not None  # set when there are slips
        k = sl.times >= t[m][0]
        i = np.clip(np.searchsorted(t, sl.times[k]) - 1, 0, t.size - 1)
        ax.plot(
            sl.times[k],
            v[i],
            "v",
            color="C3",
            ms=5,
            label=f"slips ({sl.count} in the segment, {sl.frequency_hz:.3g} Hz)",
        )
        ax.set_title(
            f"segment {seg.index}: traction, load-and-fail slips marked (mean peak "
            f"{peak * 1e12:.3g} pN, mean drop {drop * 1e12:.3g} pN)",
            fontsize=9,
        )
    else:
        ax.set_title(f"segment {seg.index}: traction (no slips detected)", fontsize=9)
    ax.set_xlabel("t [s from the start of the recording]")
    ax.set_ylabel("traction [pN]")
    ax.legend(fontsize=7, loc="lower right")
    return _save(fig, out, f"segment_{seg.index}_traction.png")


def _portrait(seg: Segment, out: Path, plt, mf) -> str | None:
    d = seg.data
    if "x_c" not in d or "n_m" not in d or d["x_c"].size < 2:
        return None
    fig, ax = plt.subplots(figsize=(5, 4.2))
    x, n = d["x_c"], d["n_m"]
    if x.size > _MAX_PLOT:
        step = int(math.ceil(x.size / _MAX_PLOT))
        x, n = x[::step], n[::step]
    ax.plot(x * 1e9, n, lw=0.5, color="k", alpha=0.7, label="recorded")
    if mf is not None:
        ax.plot(mf[1] * 1e9, mf[2], lw=1.5, color="C1", label="mean field")
    fp = (seg.predicted or {}).get("fixed_point")
    if fp:
        ax.plot([fp["x_c"] * 1e9], [fp["n_m"]], "o", color="C3", ms=5, label="fixed point")
    ax.set_xlabel("x_c [nm]")
    ax.set_ylabel("n_m")
    ax.set_title(f"segment {seg.index}: n_m - x_c phase portrait", fontsize=9)
    ax.legend(fontsize=7)
    return _save(fig, out, f"segment_{seg.index}_portrait.png")


def _lna(seg: Segment, f: np.ndarray, role: str) -> np.ndarray | None:
    """The population model's LNA spectrum of ``role`` at ``f`` (None without it)."""
    if not (seg.predicted_population or {}).get("noise"):
        return None
    from mc_ros.offline.analysis.fluctuations import lna_psd

    try:
        p = Params.from_mapping(seg.parameters, ignore=())
        return lna_psd(p, max(seg.end - seg.analysed_from, 1.0), f, role)
    except Exception:  # noqa: BLE001 - a figure without the overlay
        return None


def _spectrum_panel(ax, seg: Segment, role: str, t: np.ndarray, x: np.ndarray) -> float:
    """One panel: the recorded Welch spectrum of ``role``, the ensemble's 5-95 % spread and
    the LNA's S(f); returns the highest frequency shown."""
    _, unit, scale = _LABELS[role]
    dt = float(np.median(np.diff(t)))
    xx = x - np.polyval(np.polyfit(t - t[0], x, 1), t - t[0])
    f, P, _ = welch_psd(xx, 1.0 / dt)
    pos = f > 0
    ax.semilogy(
        f[pos], np.maximum(P[pos], 1e-300) * scale**2, lw=0.8, color="k", label=f"recorded {role}"
    )
    runs = [r[f"{role}_psd"] for r in seg.ensemble_runs if f"{role}_psd" in r]
    runs = [r for r in runs if r.size == P.size]
    if len(runs) >= 2:
        lo, hi = np.percentile(np.array(runs), [5.0, 95.0], axis=0)
        ax.fill_between(
            f[pos],
            np.maximum(lo[pos], 1e-300) * scale**2,
            np.maximum(hi[pos], 1e-300) * scale**2,
            color="C0",
            alpha=0.25,
            lw=0,
            label=f"ensemble 5-95 % ({len(runs)} runs)",
        )
    S = _lna(seg, f[pos], role)
    if S is not None:
        ax.semilogy(f[pos], S * scale**2, color="m", lw=1.3, label="population LNA S(f)")
    ax.set_ylabel(f"PSD of {role} [{unit}²/Hz]" if unit else f"PSD of {role} [1/Hz]")
    return float(f[-1])


def _spectrum(seg: Segment, out: Path, plt) -> str | None:
    d = seg.data
    if "x_c" not in d or d["x_c"].size < 16:
        return None
    t, x = d["t"], d["x_c"]
    has_tr = "traction" in d and d["traction"].size == t.size
    fig, axes = plt.subplots(
        2 if has_tr else 1, 1, figsize=(6, 6.4 if has_tr else 3.6), squeeze=False, sharex=True
    )
    ax = axes[0, 0]
    f_last = _spectrum_panel(ax, seg, "x_c", t, x)
    if has_tr:
        _spectrum_panel(axes[1, 0], seg, "traction", t, d["traction"])
        axes[1, 0].legend(fontsize=7)
    st = seg.stats.get("x_c")
    if st and st.frequency_hz:
        ax.axvline(st.frequency_hz, color="C0", lw=1, label=f"observed {st.frequency_hz:.3g} Hz")
    pred = seg.predicted or {}
    lc = pred.get("limit_cycle")
    if lc:
        ax.axvline(
            lc["frequency_hz"],
            color="C1",
            ls="--",
            lw=1.2,
            label=f"mean-field limit cycle {lc['frequency_hz']:.3g} Hz",
        )
    if pred.get("oscillation_frequency_hz"):
        ax.axvline(
            pred["oscillation_frequency_hz"],
            color="C2",
            ls=":",
            lw=1.2,
            label=f"linear (Im λ) {pred['oscillation_frequency_hz']:.3g} Hz",
        )
    fmax = max(
        [
            v
            for v in (
                st.frequency_hz if st else None,
                (lc or {}).get("frequency_hz"),
                pred.get("oscillation_frequency_hz"),
            )
            if v
        ]
        or [10.0]
    )
    ax.set_xlim(0, min(f_last, max(5 * fmax, 5.0)))
    axes[-1, 0].set_xlabel("f [Hz]")
    ax.set_title(f"segment {seg.index}: power spectrum", fontsize=9)
    ax.legend(fontsize=7)
    return _save(fig, out, f"segment_{seg.index}_spectrum.png")


def _population_band(seg: Segment) -> tuple[float, float] | None:
    """(mean, predicted SD) of the traction [N]: the population model's steady state and its
    LNA standard deviation, or None."""
    pop = seg.predicted_population or {}
    fp = pop.get("fixed_point") or {}
    tr = ((pop.get("noise") or {}).get("readouts") or {}).get("traction") or {}
    if fp.get("traction") is None or not tr.get("std"):
        return None
    return float(fp["traction"]), float(tr["std"])


def _comparison(seg: Segment, out: Path, plt, mf, model: str | None) -> str | None:
    """The recorded x_c beside the mean-field x_c; with traction, below: the recorded
    traction beside one ensemble run, both with the population mean +- predicted SD band."""
    d = seg.data
    if "x_c" not in d or d["x_c"].size < 2:
        return None
    span = _window(seg)
    t, x = d["t"], d["x_c"]
    m = t >= t[-1] - span
    run = seg.ensemble_runs[0] if seg.ensemble_runs else {}
    band = _population_band(seg)
    second = "traction" in d and d["traction"].size == t.size and (run or band)
    fig, axes = plt.subplots(
        2 if second else 1, 2, figsize=(10, 6.4 if second else 3.4), squeeze=False
    )
    axes[0, 0].plot(t[m] - t[m][0], x[m] * 1e9, lw=0.8, color="k")
    axes[0, 0].set_title(f"recorded ({model or 'unknown model'}), segment {seg.index}", fontsize=9)
    if mf is not None:
        tm = mf[0] - mf[0][0]
        mm = tm <= span
        axes[0, 1].plot(tm[mm], mf[1][mm] * 1e9, lw=1.2, color="C1")
    axes[0, 1].set_title("mean field, same parameters", fontsize=9)
    axes[0, 1].sharey(axes[0, 0])
    axes[0, 0].set_ylabel("x_c [nm]")
    if second:
        span2 = min(10.0, float(t[-1] - t[0]))
        m2 = t >= t[-1] - span2
        axes[1, 0].plot(t[m2] - t[m2][0], d["traction"][m2] * 1e12, lw=0.7, color="k")
        axes[1, 0].set_title("recorded traction", fontsize=9)
        if run and "traction" in run and run["t"].size > 1:
            rt = run["t"]
            k = rt >= rt[-1] - span2
            axes[1, 1].plot(rt[k] - rt[k][0], run["traction"][k] * 1e12, lw=0.7, color="C0")
            axes[1, 1].set_title("one ensemble run (the kernel, same parameters)", fontsize=9)
        else:
            axes[1, 1].set_title("no ensemble run", fontsize=9)
        axes[1, 1].sharey(axes[1, 0])
        for ax in axes[1]:
            if band is not None:
                mu, sd = band
                ax.axhspan((mu - sd) * 1e12, (mu + sd) * 1e12, color="m", alpha=0.15, lw=0)
                ax.axhline(mu * 1e12, color="m", lw=1.0, label="population mean ± LNA SD")
                ax.legend(fontsize=7, loc="lower right")
            ax.set_xlabel("t [s]")
        axes[1, 0].set_ylabel("traction [pN]")
    else:
        for ax in axes[0]:
            ax.set_xlabel("t [s]")
    return _save(fig, out, f"segment_{seg.index}_comparison.png")


def _phase_diagrams(a: Analysis, out: Path, plt, notes: list[str]) -> list[str]:
    """The phase diagrams (one per set of parameters other than N_c, v_u) with the
    segments' points; why the population boundaries are missing goes to ``notes``."""
    from mc_ros.core import model

    groups: dict[tuple, list[Segment]] = {}
    for seg in a.segments:
        rest = tuple(sorted((k, v) for k, v in seg.parameters.items() if k not in ("N_c", "v_u")))
        groups.setdefault(rest, []).append(seg)
    names = []
    for gi, segs in enumerate(groups.values()):
        p = Params.from_mapping(segs[0].parameters, ignore=())
        nc_max = max(15.0, 1.3 * max(s.parameters["N_c"] for s in segs))
        vu_max = max(15 * p.v0, 1.3 * max(s.parameters["v_u"] for s in segs))
        Nc = np.linspace(max(0.5, 0.02 * nc_max), nc_max, 160)
        vu = np.linspace(vu_max / 200, vu_max, 200)
        codes, _ = model.phase_grid(p, N_c=Nc, v_u=vu)
        fig, ax = plt.subplots(figsize=(6, 4.5))
        plots.draw_phases(ax, vu * 1e6, Nc, codes, legend_title="phase")
        title = "segments on the N_c - v_u phase diagram (linear analysis)"
        pop = _population_grid(p, nc_max, vu_max, notes)
        if pop is not None:
            plots.draw_population_boundaries(ax, pop[1] * 1e6, pop[0], pop[2])
            title = (
                "segments on the N_c - v_u plane: the paper's phases (colours), the "
                "population theory's (magenta)"
            )
        for seg in segs:
            ax.plot(
                seg.parameters["v_u"] * 1e6,
                seg.parameters["N_c"],
                "o",
                ms=7,
                mfc="w",
                mec="k",
                mew=1.5,
            )
            ax.annotate(
                f"{seg.index}: {seg.observed_class or '?'}",
                (seg.parameters["v_u"] * 1e6, seg.parameters["N_c"]),
                xytext=(6, 4),
                textcoords="offset points",
                color="k",
                fontsize=8,
                bbox=dict(boxstyle="round,pad=0.2", fc="w", ec="none", alpha=0.8),
            )
        ax.set_xlabel("v_u [µm/s]")
        ax.set_ylabel("N_c")
        ax.set_title(title, fontsize=8)
        names.append(_save(fig, out, "phase_diagram.png" if gi == 0 else f"phase_diagram_{gi}.png"))
    return names


#: the population theory's phase grid in the report: at most this many points per axis
POPULATION_GRID = 12


def _population_grid(
    p: Params, nc_max: float, vu_max: float, notes: list[str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(N_c, v_u [m/s], phase codes) of the population theory on a small grid (cached, also
    on disk), or None -- with the reason in ``notes`` -- when the theory is missing or
    provides no grid function (the hook: ``population_phase_grid``)."""
    Nc = np.linspace(max(0.5, 0.02 * nc_max), nc_max, POPULATION_GRID)
    vu = np.linspace(vu_max / POPULATION_GRID, vu_max, POPULATION_GRID)
    codes, why = population_phase_grid_cached(p, Nc, vu)
    if codes is None:
        note = f"population boundaries not drawn: {why}"
        if note not in notes:
            notes.append(note)
        return None
    return Nc, vu, codes


def write_report(a: Analysis, directory: str | Path) -> Path:
    """Write the figures, ``report.md`` and ``analysis.json`` into ``directory``; returns the
    path of ``report.md``. ``a`` must come from ``analyze(..., keep_data=True)``."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    plt = plots.pyplot()
    ts = _timeseries(a, out, plt)
    figs: dict[int, dict[str, str | None]] = {}
    for seg in a.segments:
        mf = None
        if seg.predicted is not None:
            try:
                p = Params.from_mapping(seg.parameters, ignore=())
                mf = mean_field_reference(p, _window(seg) if seg.data else 2.0)
            except Exception:  # noqa: BLE001 - a figure without the overlay
                mf = None
        figs[seg.index] = {
            "traction": _traction(seg, out, plt),
            "comparison": _comparison(seg, out, plt, mf, a.recording.model),
            "portrait": _portrait(seg, out, plt, mf),
            "spectrum": _spectrum(seg, out, plt),
        }
    notes: list[str] = []
    try:
        diagrams = _phase_diagrams(a, out, plt, notes)
    except Exception as exc:  # noqa: BLE001
        a.warnings.append(f"phase diagram not drawn: {exc}")
        diagrams = []
    (out / "analysis.json").write_text(json.dumps(a.to_json(), indent=1, allow_nan=False))
    md = out / "report.md"
    md.write_text(markdown(a, figs, diagrams, ts, notes))
    return md
