"""The paper's statements about its five filters, each tested as a paired difference.

Every statement the paper makes about the filters' order is one or more claims "filter
A is lower than filter B on a criterion" (all criteria are lower-is-better), over every
budget or over a range of them:

- Table 2: for each criterion, every pair of filters the table ranks apart
  (10 pairs x 4 criteria), over all cells;
- section 4.2, read literally (:data:`TEXT_CLAIMS`): QMC beats its MC twin, the
  partitioned schemes have the lowest dispersion, PARTITIONED QRS beats APF for few
  particles, APF has the lowest bias above 1000 particles.

A claim is checked on the mean over its cells ((sequence, budget) pairs where both
filters have paired draws) of A - B, with the paired bootstrap interval and the
two-sided p-value that inverts it (:func:`torchhmc.evaluate.metrics.bootstrap_p_value`).
Its verdict: ``reproduced`` when the interval lies below 0, ``reversed`` when above,
``within noise`` otherwise (the runs cannot order the two: not evidence that they are
equal), ``not tested`` without cells. Holm's step-down adjustment over the claims
checked together bounds the chance of any false "reproduced" or "reversed" in the
family at 5 % (``p_holm``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from torchhmc.evaluate.metrics import Interval, PValue, bootstrap_p_value
from torchhmc.evaluate.paired import Estimate, paired_difference, pool
from torchhmc.evaluate.ranking import PAPER_RANKS, RANKED_CRITERIA, Draws


@dataclass(frozen=True)
class Claim:
    """Filter ``lower`` is below filter ``higher`` on ``criterion``, over the cells whose
    budget lies in ``budgets`` (inclusive (low, high); None: every budget)."""

    criterion: str
    lower: str
    higher: str
    budgets: tuple[int, int] | None = None
    source: str = "Table 2"

    def covers(self, budget: int) -> bool:
        return self.budgets is None or self.budgets[0] <= budget <= self.budgets[1]


@dataclass(frozen=True)
class ClaimCheck:
    """One claim against the study: ``difference`` is lower - higher pooled over ``cells``
    (in the criterion's unit), ``p`` its two-sided p-value, ``p_holm`` Holm's adjusted p."""

    claim: Claim
    cells: int
    difference: Interval | None
    p: PValue | None
    p_holm: float | None
    verdict: str


def table2_claims() -> list[Claim]:
    """Every pair of filters Table 2 ranks apart, on each criterion, over all budgets."""
    claims = []
    for criterion in RANKED_CRITERIA:
        order = sorted(PAPER_RANKS, key=lambda f: PAPER_RANKS[f][criterion])
        for i, lower in enumerate(order):
            for higher in order[i + 1 :]:
                if PAPER_RANKS[lower][criterion] < PAPER_RANKS[higher][criterion]:
                    claims.append(Claim(criterion, lower, higher))
    return claims


_QMC = "4.2: QMC methods provide better estimates than their MC counterparts"
_DISPERSION = "4.2: PARTITIONED schemes present the lowest dispersion"
_STABLE = "4.2: QMC versions of the filters provide a more stable estimate"
_LOW_N = "4.2: APF is less efficient than PARTITIONED QRS for a low number of particles"
_HIGH_N = "4.2: PARTITIONED QRS has the lowest dispersion even for a high number of particles"
_BIAS = "4.2: the bias is slightly lower for APF as soon as N > 1000"

#: Section 4.2's statements, read literally. "Low" and "high" numbers of particles are
#: read as the budgets up to 500 and the largest one (2000); "N > 1000" as 2000.
TEXT_CLAIMS: tuple[Claim, ...] = (
    Claim("rmse_mm", "qrs", "condensation", None, _QMC),
    Claim("rmse_mm", "partitioned_qrs", "partitioned", None, _QMC),
    *(
        Claim("dispersion_mm", p, other, None, _DISPERSION)
        for p in ("partitioned", "partitioned_qrs")
        for other in ("condensation", "qrs", "apf")
    ),
    Claim("dispersion_mm", "qrs", "condensation", None, _STABLE),
    Claim("dispersion_mm", "partitioned_qrs", "partitioned", None, _STABLE),
    Claim("rmse_mm", "partitioned_qrs", "apf", (0, 500), _LOW_N),
    *(
        Claim("dispersion_mm", "partitioned_qrs", other, (2000, 2000), _HIGH_N)
        for other in ("condensation", "qrs", "partitioned", "apf")
    ),
    *(
        Claim("bias_mm", "apf", other, (2000, 2000), _BIAS)
        for other in ("condensation", "qrs", "partitioned", "partitioned_qrs")
    ),
)


def holm(p: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given."""
    order = np.argsort(p, kind="stable")
    m = len(p)
    out = np.empty(m)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * float(p[i])))
        out[i] = running
    return out.tolist()


def check_claims(
    rows: Sequence[Mapping[str, Any]],
    draws: Mapping[str, Draws],
    claims: Sequence[Claim],
    confidence: float = 0.95,
) -> list[ClaimCheck]:
    """Check each claim on the study's ``rows`` (one per (sequence, filter, budget): keys
    ``sequence``, ``filter``, ``budget``, ``runs`` and the criteria) and paired ``draws``
    (:meth:`torchhmc.evaluate.records.ResultsStore.draws`); Holm's adjustment runs over
    the claims that have cells."""
    value = {(str(r["sequence"]), int(r["budget"]), str(r["filter"])): r for r in rows}

    def cell_figure(key: tuple[str, int, str], criterion: str) -> Estimate:
        row = value[key]
        return Estimate(float(row[criterion]), np.asarray(draws[criterion][key]), int(row["runs"]))

    found: list[tuple[Claim, int, Interval | None, PValue | None]] = []
    for claim in claims:
        have = draws.get(claim.criterion, {})
        cells = sorted(
            {
                (s, b)
                for s, b, f in value
                if f == claim.lower
                and claim.covers(b)
                and (s, b, f) in have
                and (s, b, claim.higher) in have
                and (s, b, claim.higher) in value
            }
        )
        if not cells:
            found.append((claim, 0, None, None))
            continue
        a = pool([cell_figure((*c, claim.lower), claim.criterion) for c in cells])
        b = pool([cell_figure((*c, claim.higher), claim.criterion) for c in cells])
        diff = paired_difference(a, b, confidence)
        found.append(
            (claim, len(cells), diff, bootstrap_p_value(diff.value, a.draws - b.draws, a.runs))
        )
    tested = [i for i, (_, n, _, _) in enumerate(found) if n]
    adjusted = dict(zip(tested, holm([found[i][3].value for i in tested]), strict=True))
    checks = []
    for i, (claim, n, diff, p) in enumerate(found):
        if diff is None:
            verdict = "not tested"
        elif diff.hi < 0.0:
            verdict = "reproduced"
        elif diff.lo > 0.0:
            verdict = "reversed"
        else:
            verdict = "within noise"
        checks.append(ClaimCheck(claim, n, diff, p, adjusted.get(i), verdict))
    return checks
