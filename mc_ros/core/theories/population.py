"""The population model as a :class:`~mc_ros.core.theories.base.Theory`: the large-N limit
of the stochastic kernel over molecule extensions (:mod:`mc_ros.core.population`,
docs/population.md) -- its steady states and their stability, Hopf points along v_u and N_c,
the N_c-v_u phase grid and a classified trajectory."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from mc_ros.core import population
from mc_ros.core.labels import Phase
from mc_ros.core.params import Params
from mc_ros.core.theories.base import Capability, PhaseGrid, Theory, TheoryResult, fmt

__all__ = ["PopulationTheory"]

#: --integrate: simulated time [s] and grid resolution
T_END = 20.0
RESOLUTION = 0.5
#: --boundaries: points of each Hopf scan
HOPF_POINTS = 16
#: the members of ``mc_stability --theory population --json`` in their order
LAYOUT = (
    "theory",
    "phase",
    "eigenvalues",
    "oscillation_frequency_hz",
    "fixed_point",
    "steady_states",
    "coefficients",
    "error",
    "note",
)
_STEADY_ROWS = (
    ("x_c", "m"),
    ("y", "m"),
    ("n_m", ""),
    ("n_c", ""),
    ("traction", "N"),
    ("filament_velocity", "m/s"),
)


class PopulationTheory(Theory):
    """The population model (docs/population.md), for a rigid substrate."""

    name = "population"
    description = "the population model: the kernel's large-N limit over molecule extensions"
    capabilities = (
        Capability.STEADY_STATES
        | Capability.BOUNDARIES
        | Capability.PHASE_GRID
        | Capability.INTEGRATE
        | Capability.NOISE
    )
    grid_parameters = frozenset({"N_c", "v_u"})
    default_grid_points = 12

    def analyse(self, p: Params) -> TheoryResult:
        """:func:`mc_ros.core.population.analyse` as a typed result."""
        doc = population.analyse(p)
        return TheoryResult(
            theory=self.name,
            phase=Phase(doc["phase"]),
            fixed_point=doc["fixed_point"],
            steady_states=doc["steady_states"],
            eigenvalues=doc["eigenvalues"],
            oscillation_frequency_hz=doc["oscillation_frequency_hz"],
            error=doc.get("error"),
            note=doc.get("note"),
            details={"coefficients": doc["coefficients"]},
            layout=LAYOUT,
        )

    def boundaries(self, p: Params, v_u_max: float | None = None) -> dict[str, Any]:
        """Hopf points along v_u (up to ``v_u_max``, default 20 v0) and along N_c:
        ``hopf_v_u`` [m/s], ``hopf_N_c``, ``hopf_frequency_hz`` (``v_u``, ``N_c``) and the
        ranges searched (``v_u_searched``, ``N_c_searched``)."""
        v_hi = v_u_max if v_u_max is not None else 20 * p.v0
        hv = population.hopf_points_vu(p, (min(0.05 * p.v0, 0.5 * v_hi), v_hi), HOPF_POINTS)
        hn = population.hopf_points_Nc(p, None, HOPF_POINTS)
        return {
            "hopf_v_u": [h["v_u"] for h in hv["hopf"]],
            "hopf_N_c": [h["N_c"] for h in hn["hopf"]],
            "hopf_frequency_hz": {
                "v_u": [h["frequency_hz"] for h in hv["hopf"]],
                "N_c": [h["frequency_hz"] for h in hn["hopf"]],
            },
            "v_u_searched": hv["searched"],
            "N_c_searched": hn["searched"],
        }

    def phase_grid(
        self,
        p: Params,
        axes: Mapping[str, np.ndarray],
        *,
        processes: int = 1,
        progress: Callable[[int], None] | None = None,
    ) -> PhaseGrid:
        """:func:`mc_ros.core.population.phase_diagram` on the N_c-v_u plane (~0.2 s a point,
        spread over ``processes`` worker processes)."""
        names = self._check_axes(axes)
        N_c, v_u = np.asarray(axes["N_c"], float), np.asarray(axes["v_u"], float)
        d = population.phase_diagram(p, N_c, v_u, processes=processes, progress=progress)
        arrays = (d["phase"], d["frequency_hz"], d["leading_real"])
        if names[0] == "v_u":
            arrays = tuple(a.T for a in arrays)
        values = (N_c, v_u) if names[0] == "N_c" else (v_u, N_c)
        return PhaseGrid(names, values, arrays[0], arrays[1], arrays[2])

    def integrate(self, p: Params, *, law: str = "linear", method: str = "LSODA") -> dict[str, Any]:
        """:func:`mc_ros.core.population.integrate` over 20 s from the free state, classified,
        with ``period_s``; the model has one force-velocity law and its own solver, so
        ``law`` and ``method`` do not apply."""
        t = population.integrate(p, T_END, resolution=RESOLUTION).to_json()
        t["period_s"] = 1.0 / t["frequency_hz"] if t.get("frequency_hz") else None
        return t

    def noise(self, p: Params, *, duration_s: float | None = None) -> Any:
        """:func:`mc_ros.core.population.noise.noise_analysis` (docs/noise.md): the
        linear-noise approximation about the stable steady state."""
        from mc_ros.core.population.noise import noise_analysis

        return noise_analysis(p, duration_s=duration_s)

    def table(self, doc: Mapping[str, Any]) -> str:
        lines = [
            f"mc_stability --theory {self.name}",
            f"  phase                     {doc['phase']}",
        ]
        if "error" in doc:
            lines.append(f"  error                     {doc['error']}")
        for i, s in enumerate(doc["steady_states"]):
            lines.append(f"  steady state {i + 1} ({s['phase']})")
            for k, unit in _STEADY_ROWS:
                lines.append(f"    {k + (f' [{unit}]' if unit else ''):<24}{fmt(s[k])}")
        for re, im in doc["eigenvalues"]:
            lines.append(
                f"  eigenvalue [1/s]          {re:.6g} {'+' if im >= 0 else '-'} {abs(im):.6g} i"
            )
        lines.append(f"  oscillation freq. [Hz]    {fmt(doc['oscillation_frequency_hz'])}")
        if "hopf_v_u" in doc:
            for key, label in (("v_u", "Hopf v_u [m/s]"), ("N_c", "Hopf N_c")):
                lo, hi = doc[f"{key}_searched"]
                found = ", ".join(fmt(v) for v in doc[f"hopf_{key}"]) or "-"
                lines.append(f"  {label:<26}{found}  (searched {fmt(lo)} .. {fmt(hi)})")
        if "trajectory" in doc:
            t = doc["trajectory"]
            lines.append(
                f"  trajectory                {t['class']}  f = {fmt(t['frequency_hz'])} Hz, "
                f"amplitude x_c = {fmt(t['amplitude_x_c'])} m, amplitude traction = "
                f"{fmt(t['amplitude_traction'])} N"
            )
        if doc.get("note"):
            lines.append(f"  note: {doc['note']}")
        return "".join(line + "\n" for line in lines)
