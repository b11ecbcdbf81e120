"""The search diagnostic: is a tracking error the cue's fault or the search's?

Under the same observation, the log-likelihood of the truth's pose (the body
model's fit to the ground-truth joints, the best pose the model can take) is
compared with the log-likelihood of the tracker's estimate:

- where the estimate scores at least as high as the truth while it is far from
  it (mean joint error above ``fault_mm``), the cue prefers a wrong pose: the
  likelihood is at fault, and no search would fix that frame;
- where the truth scores higher, the peak was there to be found: the search
  lost it, and ``search_gap_nats`` (truth minus estimate) says by how much.

A large error with a low ``cue_fault_share`` is the search's fault; with a high
one, the cue's. The gap is in nats at the likelihood's sharpness, which is
reported beside it (doubling the sharpness doubles the gap).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SearchDiagnostic:
    """cue_fault_share: share of (run, frame) where the estimate scores at least as
    high as the truth while more than ``fault_mm`` from it; search_gap_nats: mean
    over (run, frame) of the truth's log-likelihood minus the estimate's;
    truth_better_share: share of (run, frame) where the truth scores higher;
    fault_mm: the error threshold; sharpness: the likelihood's, for the gap's scale."""

    cue_fault_share: float
    search_gap_nats: float
    truth_better_share: float
    fault_mm: float
    sharpness: float

    def as_dict(self) -> dict[str, float]:
        return {
            "cue_fault_share": round(self.cue_fault_share, 4),
            "search_gap_nats": round(self.search_gap_nats, 3),
            "truth_better_share": round(self.truth_better_share, 4),
            "search_fault_mm": self.fault_mm,
            "search_gap_sharpness": self.sharpness,
        }


def search_diagnostic(
    truth_log_l: np.ndarray,
    estimate_log_l: np.ndarray,
    error_mm: np.ndarray,
    sharpness: float,
    fault_mm: float = 100.0,
) -> SearchDiagnostic:
    """The diagnostic of R runs over T frames.

    truth_log_l: (T,) log p(z_t | truth's pose); estimate_log_l: (R, T)
    log p(z_t | estimate of run r); error_mm: (R, T) mean joint error of the
    estimate, millimetres. Frames where either score is not finite are left out.
    """
    est = np.asarray(estimate_log_l, np.float64)
    err = np.asarray(error_mm, np.float64)
    truth = np.asarray(truth_log_l, np.float64)
    if est.shape != err.shape or est.ndim != 2 or truth.shape != est.shape[1:]:
        raise ValueError(
            f"truth_log_l {truth.shape}, estimate_log_l {est.shape}, error_mm {err.shape}: "
            "expected (T,), (R, T), (R, T)"
        )
    truth = np.broadcast_to(truth[None], est.shape)
    ok = np.isfinite(truth) & np.isfinite(est)
    if not ok.any():
        nan = float("nan")
        return SearchDiagnostic(nan, nan, nan, float(fault_mm), float(sharpness))
    fault = (est >= truth) & (err > fault_mm)
    return SearchDiagnostic(
        cue_fault_share=float(fault[ok].mean()),
        search_gap_nats=float((truth - est)[ok].mean()),
        truth_better_share=float((truth > est)[ok].mean()),
        fault_mm=float(fault_mm),
        sharpness=float(sharpness),
    )
