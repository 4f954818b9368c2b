"""A theory's prediction computed off the caller's thread -- by default the population
model's, for sim_node's /diagnostics (``predicted_phase_population``,
``predicted_traction_population``): the stream never waits for the theory's
:meth:`~mc_ros.core.theory.Theory.analyse` (0.1-0.5 s for the population model); until it has
finished for the current parameters both read ``pending``.
"""

from __future__ import annotations

import threading

from mc_ros.core.params import Params
from mc_ros.core.theory import Theory, get_theory

__all__ = ["BackgroundAnalysis", "PENDING"]

#: what the values read while the analysis of the current parameters runs
PENDING = "pending"


class BackgroundAnalysis:
    """``theory``'s analysis (default: the registry's ``population``) of the latest
    :meth:`submit`\\ ted parameters in a daemon thread, as its JSON document
    (:meth:`~mc_ros.core.theory.TheoryResult.to_json`).

    One computation at a time; parameters submitted meanwhile replace each other, and only
    the latest is computed next (a result for superseded parameters is dropped)."""

    def __init__(self, theory: Theory | None = None) -> None:
        self.theory = theory if theory is not None else get_theory("population")
        self._lock = threading.Lock()
        self._want: Params | None = None  # latest submitted
        self._done: tuple[Params, dict] | None = None
        self._thread: threading.Thread | None = None
        self._closed = False

    def submit(self, p: Params) -> None:
        """Analyse ``p`` (in the background); the values read ``pending`` until done."""
        with self._lock:
            self._want = p
            if self._closed:
                return
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(
                    target=self._work, name=f"{self.theory.name}-analysis", daemon=True
                )
                self._thread.start()

    def _work(self) -> None:
        while True:
            with self._lock:
                p = self._want
                if p is None or self._closed or (self._done is not None and self._done[0] is p):
                    self._thread = None
                    return
            try:
                res = self.theory.analyse(p).to_json()
            except Exception as exc:  # noqa: BLE001 - reported in the values, never raised
                res = {"phase": "NFP", "fixed_point": None, "error": str(exc)}
            with self._lock:
                self._done = (p, res)

    def close(self, timeout_s: float = 10.0) -> bool:
        """No more analyses; wait up to ``timeout_s`` [s] for the running one to finish (so
        that the interpreter never shuts down under a computing thread). True if it ended."""
        with self._lock:
            self._closed = True
            thread = self._thread
        if thread is not None:
            thread.join(timeout_s)
            return not thread.is_alive()
        return True

    def result(self) -> dict | None:
        """The theory's document for the latest submitted parameters, or None while pending."""
        with self._lock:
            if self._done is None or self._done[0] is not self._want:
                return None
            return self._done[1]

    def values(self) -> dict[str, str]:
        """``predicted_phase_population`` and ``predicted_traction_population`` [N] as
        strings (``pending`` while computing; the traction ``none`` without a steady state)."""
        res = self.result()
        if res is None:
            return {"predicted_phase_population": PENDING, "predicted_traction_population": PENDING}
        fp = res.get("fixed_point")
        return {
            "predicted_phase_population": str(res.get("phase")),
            "predicted_traction_population": "none" if not fp else f"{fp['traction']:.6g}",
        }
