"""The publishing budget of a sim_node tick: how many samples one tick may put out.

The simulator's compute budget (``TICK_BUDGET_FRACTION`` of the tick period) bounds how long a
tick computes, not how many samples it returns: with few events per sample (small N_m and
N_c, slow rates, ``publish_rate`` 10000) and ``real_time_factor`` 1000, the kernel returns tens
of thousands of samples in a few milliseconds, and putting them out -- six DDS writes per
sample and the bag -- would take seconds, during which no service would be answered.

:class:`PublishBudget` measures what putting out one sample costs (encode, publish, record:
the median over the last batches, robust to a GC pause) and caps each batch so that its output
fits in its share of the tick period. Samples held back this way are not lost: the pacer counts
them as lag, the next ticks produce them, and a node that cannot keep up says so on
/diagnostics ("cannot keep up", ``output_capped``) instead of freezing. No ROS import.
"""

from __future__ import annotations

import statistics
from collections import deque

__all__ = ["PublishBudget"]


class PublishBudget:
    """Samples per tick whose output fits in ``seconds`` [s] of wall time.

    ``guess``: cost [s] of one sample before the first measurement; ``history``: number of
    batches the median is taken over.
    """

    def __init__(self, seconds: float, guess: float = 5e-5, history: int = 15):
        if not seconds > 0:
            raise ValueError(f"seconds = {seconds!r}: must be > 0")
        self.seconds = float(seconds)
        self.guess = float(guess)
        self._costs: deque[float] = deque(maxlen=history)
        self.capped = 0  #: batches cut to the budget

    @property
    def cost(self) -> float:
        """Cost [s] of putting out one sample (median of the recent batches)."""
        return statistics.median(self._costs) if self._costs else self.guess

    @property
    def max_samples(self) -> int:
        """Samples one tick may put out (at least 1)."""
        return max(1, int(self.seconds / self.cost))

    def limit(self, n: int) -> int:
        """``n`` samples due, capped to the budget (a cut is counted in :attr:`capped`)."""
        cap = self.max_samples
        if n > cap:
            self.capped += 1
            return cap
        return n

    def spent(self, samples: int, seconds: float) -> None:
        """``samples`` were put out in ``seconds`` [s] of wall time."""
        if samples > 0 and seconds >= 0:
            self._costs.append(seconds / samples)
