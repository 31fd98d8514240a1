"""The paper-claims table (``afcjax reproduce claims``): how each claim is judged, on hand-made tables."""
import numpy as np
import pandas as pd
import pytest

from afcjax import cli
from afcjax.validation import ParameterError
from afcjax.paper import claims, reproduce, scenario

WIDTHS = reproduce.FIG5_WIDTHS


def _walked(last_walking):
    return pd.Series([w <= last_walking + 1e-9 for w in WIDTHS], index=WIDTHS)


@pytest.mark.parametrize("last, verdict", [(0.22, "yes"), (0.21, "within 0.01 m"), (0.23, "within 0.01 m"),
                                           (0.20, "no"), (0.27, "no")])
def test_a_threshold_claim_holds_at_its_width_or_one_width_off(last, verdict):
    """Walked up to ``last`` and fell beyond, judged against the paper's 0.22 m; never falling is no threshold."""
    assert claims.threshold_verdict(_walked(last), 0.22)[1] == verdict


def test_walks_that_do_not_split_at_one_width_are_not_a_threshold():
    walked = _walked(0.22)
    walked.loc[0.25] = True  # falls at 0.23 and 0.24 but walks 0.25
    measured, verdict = claims.threshold_verdict(walked, 0.22)
    assert verdict == "no" and "0.25" in measured


def _fig5_tables(step_last=0.22, velocity_last=0.26, both_last=0.27, velocity_boost=0.05):
    """Per-walk and per-cycle tables shaped as reproduce_fig5's: every walk 7 cycles, the span cycle boosted."""
    walks, rows = [], []
    for variant, last in (("none", 0.19), ("step length", step_last), ("velocity", velocity_last), ("both", both_last)):
        for w in WIDTHS:
            walks.append(dict(variant=variant, width=w, completed=w <= last + 1e-9, status="completed", fall_cycle=np.nan))
            for n in range(1, 8):
                u = 0.6 + (0.2 if n == scenario.FIG5_STEP else 0.0) + (velocity_boost if variant == "velocity" else 0.0)
                rows.append(dict(variant=variant, width=w, cycle=n, u_f=u, u_fd=0.6))
    return pd.DataFrame(walks), pd.DataFrame(rows)


def test_fig5_claims_as_the_paper_states_them_all_hold():
    walks, cycles = _fig5_tables()
    verdicts = {c.source: c.verdict for c in claims.fig5_claims("robust", walks, cycles, 0.6)}
    assert verdicts == {"Fig. 5 (a)": "yes", "Fig. 5 (b)": "yes", "Fig. 5 (c)": "yes", "eq. 6": "yes",
                        "section 4.2.1": "yes"}


def test_fig5_claims_fail_where_the_walks_say_otherwise():
    """Both substrategies falling at 0.27 m, and eq. 6 leaving u_f unchanged, are failures of (c) and of eq. 6."""
    walks, cycles = _fig5_tables(both_last=0.26, velocity_boost=0.0)
    verdicts = {c.source: c.verdict for c in claims.fig5_claims("robust", walks, cycles, 0.6)}
    assert verdicts["Fig. 5 (c)"] == "no" and verdicts["eq. 6"] == "no" and verdicts["Fig. 5 (a)"] == "yes"


def test_appendix_c_claims_read_the_adjustment_and_span_cycles():
    span = reproduce.KAPPA_STEP
    rows = [dict(variant="whole strategy", material=m, cycle=n, u_fd=0.6,
                 u_f={span - 2: 0.6, span - 1: 0.55, span: 0.8}.get(n, 0.6),
                 x_fc={span - 2: 0.10, span - 1: 0.07, span: 0.14}.get(n, 0.10))
            for m in ("PVC", "poplar board") for n in range(1, 9)]
    verdicts = [c.verdict for c in claims.appendix_c_claims("robust", pd.DataFrame(rows))]
    assert verdicts == ["yes"] * 4
    rows = [dict(r, u_f=0.65) if r["cycle"] == span - 1 else r for r in rows]  # the adjustment ends fast: C.4 fails
    assert [c.verdict for c in claims.appendix_c_claims("robust", pd.DataFrame(rows))] == ["no", "yes", "yes", "yes"]


def test_claims_run_every_preset_at_its_own_speed(tmp_path):
    args = cli.build_parser().parse_args(["reproduce", "claims", "--out", str(tmp_path), "--preset", "robust"])  # not cli.main: it would choose the CPU devices
    with pytest.raises(ParameterError, match="leave out ..preset and ..u.fd"):
        args.func(args)
