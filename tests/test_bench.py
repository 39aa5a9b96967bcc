"""The keypoint-level bench's starts: the jitter of a start and the spread of the suite mean over them."""

import numpy as np
import pytest
import torch

from egomocap.synth.bench import START_JITTER_M, jitter_start, spread_markdown, spread_rows


class _Fit:
    def __init__(self):
        self.v = {"transl": torch.zeros(5, 3, dtype=torch.float64)}


def test_start_zero_is_the_fit_as_it_is_and_each_later_start_moves_by_a_micrometre_of_its_own():
    f0, f1, f1b, f2 = _Fit(), _Fit(), _Fit(), _Fit()
    for f, k in ((f0, 0), (f1, 1), (f1b, 1), (f2, 2)):
        jitter_start(f, k)
    assert (f0.v["transl"] == 0).all()
    moved = f1.v["transl"].abs()
    assert (moved > 0).all() and moved.max() < 6 * START_JITTER_M
    torch.testing.assert_close(f1.v["transl"], f1b.v["transl"], rtol=0, atol=0)  # seeded by the start
    assert not torch.equal(f1.v["transl"], f2.v["transl"])
    assert f1.v["transl"].dtype == torch.float64
    leaf = _Fit()
    leaf.v["transl"].requires_grad_(True)
    jitter_start(leaf, 3)
    assert leaf.v["transl"].is_leaf and leaf.v["transl"].requires_grad  # Adam can still take it


def test_the_spread_is_the_standard_deviation_of_the_suite_mean_over_the_starts():
    # two sequences, three starts: the suite means per start are 10, 12, 17 mm (MPJPE)
    rows = [{"start": k, "MPJPE": m, "PA-MPJPE": 5.0, "W-MPJPE": np.nan, "scale_error": 0.01}
            for k, pair in enumerate([(8.0, 12.0), (12.0, 12.0), (16.0, 18.0)]) for m in pair]
    (row,) = spread_rows({"full": rows}, starts=3)
    assert row["MPJPE"] == pytest.approx(np.std([10.0, 12.0, 17.0], ddof=1))
    assert row["PA-MPJPE"] == 0.0 and row["scale_error"] == pytest.approx(0.0)
    assert np.isnan(row["W-MPJPE"])  # no sequence has a value
    (one,) = spread_rows({"full": [r for r in rows if r["start"] == 0]}, starts=1)
    assert np.isnan(one["MPJPE"])
    md = spread_markdown([{"label": "full", **row}], 3)
    assert "Spread over 3 starts" in md and f"| full | {row['MPJPE']:.1f} | 0.0 | – | 0.000 |" in md
