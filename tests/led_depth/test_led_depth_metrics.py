import math

import numpy as np
import pytest
import torch

from led_depth.metrics import KEYS, MetricAccumulator, depth_metrics

# gt 10 m everywhere, predictions 10, 12, 15, 19 m -> ratios 1, 1.2, 1.5, 1.9
GT = [10.0, 10.0, 10.0, 10.0]
PRED = [10.0, 12.0, 15.0, 19.0]


def test_each_metric_by_hand():
    m = depth_metrics(np.array(PRED), np.array(GT))
    # errors gt - pred: 0, -2, -5, -9
    assert m["rmse"] == pytest.approx(math.sqrt((0 + 4 + 25 + 81) / 4))          # 5.2440
    assert m["abs_rel"] == pytest.approx((0 + 0.2 + 0.5 + 0.9) / 4)               # 0.4
    assert m["sq_rel"] == pytest.approx((0 + 0.4 + 2.5 + 8.1) / 4)                # 2.75
    assert m["log10"] == pytest.approx((0 + 0.0791812 + 0.1760913 + 0.2787536) / 4, abs=1e-6)
    e = [0.0, 0.1823216, 0.4054651, 0.6418539]                                  # ln(pred / gt)
    mean_e, mean_e2 = sum(e) / 4, sum(x * x for x in e) / 4
    assert m["rmse_log"] == pytest.approx(math.sqrt(mean_e2), abs=1e-6)           # 0.3904
    assert m["silog"] == pytest.approx(100 * math.sqrt(mean_e2 - mean_e ** 2), abs=1e-4)  # 24.06
    assert (m["d1"], m["d2"], m["d3"]) == (0.5, 0.75, 1.0)                     # < 1.25, 1.5625, 1.953
    assert m["n"] == 4
    assert set(KEYS) <= set(m)


def test_hand_values_literal():
    m = depth_metrics(torch.tensor(PRED), torch.tensor(GT))
    assert m["rmse"] == pytest.approx(5.244044, abs=1e-6)
    assert m["rmse_log"] == pytest.approx(0.390391, abs=1e-6)
    assert m["silog"] == pytest.approx(24.0632, abs=1e-4)
    assert m["log10"] == pytest.approx(0.133507, abs=1e-6)


def test_silog_is_scale_invariant_and_symmetric_ratio():
    gt = np.array([2.0, 5.0, 30.0, 70.0])
    m = depth_metrics(1.8 * gt, gt)
    assert m["silog"] == pytest.approx(0.0, abs=1e-5)
    assert m["rmse_log"] == pytest.approx(math.log(1.8))
    assert m["d1"] == 0.0 and m["d3"] == 1.0  # ratio 1.8: not < 1.25 nor < 1.5625, but < 1.953
    # max(gt/pred, pred/gt): under- and over-estimation by the same factor count alike
    assert depth_metrics(gt / 1.3, gt)["d1"] == depth_metrics(gt * 1.3, gt)["d1"] == 0.0


def test_mask_and_invalid_gt_are_excluded():
    pred = np.array([[10.0, 50.0], [12.0, 1.0]])
    gt = np.array([[10.0, np.inf], [10.0, 0.0]])
    m = depth_metrics(pred, gt)
    assert m["n"] == 2 and m["rmse"] == pytest.approx(math.sqrt(2.0))
    m = depth_metrics(pred, gt, mask=np.array([[True, True], [False, False]]))
    assert m["n"] == 1 and m["rmse"] == 0.0


def test_numpy_and_torch_agree():
    rng = np.random.default_rng(0)
    gt = rng.uniform(1, 100, (2, 1, 8, 8))
    pred = gt * rng.uniform(0.7, 1.4, gt.shape)
    a, b = depth_metrics(pred, gt), depth_metrics(torch.from_numpy(pred).float(), torch.from_numpy(gt).float())
    for k in KEYS:
        assert a[k] == pytest.approx(b[k], rel=1e-5)


def test_pooled_accumulator_equals_all_pixels_and_batch_mean_differs():
    rng = np.random.default_rng(1)
    gt = rng.uniform(1, 100, (5, 1, 6, 6))
    pred = gt * rng.uniform(0.5, 1.6, gt.shape)
    masks = rng.random(gt.shape) < 0.6
    pooled, batch = MetricAccumulator("pooled"), MetricAccumulator("batch")
    for sl in (slice(0, 1), slice(1, 5)):  # unequal batches
        pooled.update(pred[sl], gt[sl], masks[sl])
        batch.update(pred[sl], gt[sl], masks[sl])
    ref = depth_metrics(pred, gt, masks)
    got = pooled.compute()
    for k in KEYS:
        assert got[k] == pytest.approx(ref[k], rel=1e-9)
    per = [depth_metrics(pred[sl], gt[sl], masks[sl]) for sl in (slice(0, 1), slice(1, 5))]
    b = batch.compute()
    assert b["rmse"] == pytest.approx((per[0]["rmse"] + per[1]["rmse"]) / 2)
    assert b["rmse"] != pytest.approx(ref["rmse"], rel=1e-6)


def test_distance_bins():
    gt = np.array([5.0, 15.0, 15.0, 99.0, 100.0])
    pred = np.array([6.0, 15.0, 17.0, 100.0, 90.0])
    acc = MetricAccumulator(bin_edges=range(0, 101, 10))
    acc.update(pred, gt)
    rows = acc.compute_bins()
    assert [r["n"] for r in rows] == [1, 2, 0, 0, 0, 0, 0, 0, 0, 2]  # 100 m lands in the last bin
    assert rows[0]["rmse"] == pytest.approx(1.0)
    assert rows[1]["rmse"] == pytest.approx(math.sqrt(2.0))
    assert rows[9]["rmse"] == pytest.approx(math.sqrt((1 + 100) / 2))
    assert math.isnan(rows[2]["rmse"])
