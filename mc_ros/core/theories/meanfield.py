"""The paper's mean-field theory as a :class:`~mc_ros.core.theories.base.Theory`: the ODE of
Appendix A, its fixed point, linear stability (Appendices B-D), the boundaries along v_u, the
phase on a grid of any two parameters and the classified ODE trajectory
(:mod:`mc_ros.core.model`, :mod:`mc_ros.core.dynamics`)."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from mc_ros.core import model
from mc_ros.core.params import Params
from mc_ros.core.theories.base import Capability, PhaseGrid, Theory, TheoryResult, fmt

__all__ = ["MeanFieldTheory"]

#: the members of ``mc_stability --json`` in their order
LAYOUT = (
    "phase",
    "fixed_point_exists",
    "fixed_point",
    "unstable_branch_n_c",
    "coefficients",
    "coefficients_closed_form",
    "eigenvalues",
    "oscillation_frequency_hz",
    "hopf_frequency_hz",
    "saddle_node_N_c",
    "parameters",
    "dimensionless",
    "coefficients_cubic",
    "coefficients_cubic_closed_form",
)
_CUBIC = ("A'", "B'", "C'")


class MeanFieldTheory(Theory):
    """The paper's mean-field ODE (Ghosh et al., arXiv:2011.13767, Appendix A)."""

    name = "meanfield"
    description = "the paper's mean-field ODE (default)"
    capabilities = (
        Capability.STEADY_STATES
        | Capability.BOUNDARIES
        | Capability.PHASE_GRID
        | Capability.INTEGRATE
    )
    grid_parameters = None
    default_grid_points = 400

    def analyse(self, p: Params) -> TheoryResult:
        """:func:`mc_ros.core.model.analyse` (stable branch) with the paper's coefficients;
        for k_off = 0 also the cubic of Appendix D (``coefficients_cubic``)."""
        res = model.analyse(p)
        details: dict[str, Any] = {
            "fixed_point_exists": res.fixed_point_exists,
            "unstable_branch_n_c": res.unstable_branch_n_c,
            "coefficients": res.coefficients,
            "coefficients_closed_form": res.coefficients_closed_form,
            "hopf_frequency_hz": res.hopf_frequency_hz,
            "saddle_node_N_c": res.saddle_node_N_c,
            "parameters": p.to_dict(),
            "dimensionless": dict(vars(p.dimensionless())),
        }
        if p.k_off == 0:  # Appendix D: the cubic of the permanently bound case
            d = p.dimensionless()
            cj = model.coefficients_koff0(d)
            cf = model.coefficients_koff0_closed_form(d)
            details["coefficients_cubic"] = {k: float(v) for k, v in zip(_CUBIC, cj)}
            details["coefficients_cubic_closed_form"] = {k: float(v) for k, v in zip(_CUBIC, cf)}
        fp = res.fixed_point
        return TheoryResult(
            theory=self.name,
            phase=res.phase,
            fixed_point=fp,
            steady_states=[{**fp, "phase": res.phase}] if fp is not None else [],
            eigenvalues=res.eigenvalues_per_s,
            oscillation_frequency_hz=res.oscillation_frequency_hz,
            details=details,
            layout=LAYOUT,
        )

    def boundaries(self, p: Params, v_u_max: float | None = None) -> dict[str, Any]:
        """``boundaries``: the Hopf and node/spiral v_u [m/s] crossing p's N_c and the saddle
        node (:func:`mc_ros.core.model.boundaries`)."""
        return {"boundaries": model.boundaries(p, v_u_max)}

    def phase_grid(
        self,
        p: Params,
        axes: Mapping[str, np.ndarray],
        *,
        processes: int = 1,
        progress: Callable[[int], None] | None = None,
    ) -> PhaseGrid:
        """:func:`mc_ros.core.model.phase_grid` (vectorised, one process); the frequency is
        sqrt(C/A) at SS and US points."""
        names = self._check_axes(axes)
        values = (np.asarray(axes[names[0]], float), np.asarray(axes[names[1]], float))
        code, info = model.phase_grid(p, **{names[0]: values[0], names[1]: values[1]})
        phase = np.where(info["fixed_point_exists"], model.PHASE_NAMES[code], "NFP")
        if progress is not None:
            progress(int(code.size))
        return PhaseGrid(names, values, phase.astype(object), info["hopf_frequency_hz"])

    def integrate(self, p: Params, *, law: str = "linear", method: str = "LSODA") -> dict[str, Any]:
        """:func:`mc_ros.core.dynamics.classify` from the perturbed fixed point."""
        from mc_ros.core import dynamics

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return dynamics.classify(p, law=law, method=method).to_json()

    def table(self, doc: Mapping[str, Any]) -> str:
        p = doc["parameters"]
        lines = [
            f"mc_stability  N_c = {p['N_c']:g}, v_u = {p['v_u']:.6g} m/s "
            f"(v_u~ = {doc['dimensionless']['v_u']:.6g}), N_m = {p['N_m']:g}",
            f"  phase                     {doc['phase']}",
            f"  fixed point exists        {doc['fixed_point_exists']}",
        ]
        fp = doc["fixed_point"]
        if fp:
            lines += [
                f"  x_c0 [m]                  {fp['x_c']:.6g}",
                f"  y0 [m]                    {fp['y']:.6g}",
                f"  n_m0                      {fp['n_m']:.6g}",
                f"  n_c0 (stable branch)      {fp['n_c']:.6g}",
                f"  n_c0 (unstable branch)    {fmt(doc['unstable_branch_n_c'])}",
            ]
        c = doc["coefficients"]
        lines.append("  A, B, C, D                " + ", ".join(fmt(c[k]) for k in "ABCD"))
        lines += _eigenvalue_lines(doc["eigenvalues"])
        lines += [
            f"  oscillation freq. [Hz]    {fmt(doc['oscillation_frequency_hz'])}",
            f"  sqrt(C/A) freq. [Hz]      {fmt(doc['hopf_frequency_hz'])}",
            f"  saddle node N_c*          {fmt(doc['saddle_node_N_c'])}",
        ]
        if "boundaries" in doc:
            b = doc["boundaries"]
            lo, hi = b["v_u_searched"]
            lines += [
                "  Hopf v_u [m/s]            " + (", ".join(fmt(v) for v in b["hopf_v_u"]) or "-"),
                "  node/spiral v_u [m/s]     "
                + (", ".join(fmt(v) for v in b["node_spiral_v_u"]) or "-"),
                f"  v_u searched [m/s]        {fmt(lo)} .. {fmt(hi)}",
            ]
        if "trajectory" in doc:
            t = doc["trajectory"]
            lines.append(
                f"  trajectory                {t['class']}  f = {fmt(t['frequency_hz'])} Hz, "
                f"amplitude x_c = {fmt(t['amplitude_x_c'])} m"
            )
        return "".join(line + "\n" for line in lines)


def _eigenvalue_lines(eigenvalues: list[list[float]]) -> list[str]:
    return [
        f"  eigenvalue [1/s]          {re:.6g} {'+' if im >= 0 else '-'} {abs(im):.6g} i"
        for re, im in eigenvalues
    ]
