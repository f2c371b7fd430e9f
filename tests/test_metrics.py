import json

import numpy as np
import pytest

from rooftops.config import EvaluateConfig
from rooftops.evaluate.metrics import (
    count_scores,
    overlap_table,
    plane_scores,
    rand_index,
)

CFG = EvaluateConfig()
NONE = {"1:1": 0, "1:M": 0, "N:1": 0, "N:M": 0, "1:0": 0, "0:1": 0}


def scores(truth, pred, area=None, **kw):
    truth, pred = np.asarray(truth), np.asarray(pred)
    area = np.ones(truth.size) if area is None else np.asarray(area, float)
    args = {"overlap": CFG.overlap, "relation": CFG.relation, "large_plane_area": CFG.large_plane_area} | kw
    out = plane_scores(truth, pred, area, **args)
    json.dumps(out, allow_nan=False)  # plain, JSON-serialisable values
    return out


def relations(counts):
    return NONE | counts


def faces(*runs):
    """Concatenate (label, count) runs into a label array."""
    return np.concatenate([np.full(n, label) for label, n in runs])


# --- overlap table ------------------------------------------------------------------


def test_overlap_table_areas_and_original_ids():
    truth = [5, 5, 5, 9, 9, -1, -1]
    pred = [2, 2, -1, 2, 8, 8, -1]
    ov = overlap_table(truth, pred, [1, 2, 3, 4, 5, 6, 7])
    assert ov.truth_ids.tolist() == [5, 9]
    assert ov.pred_ids.tolist() == [2, 8]
    assert ov.table.tolist() == [[3, 0], [4, 5]]
    assert ov.truth_area.tolist() == [6, 9]  # includes the faces predicted -1
    assert ov.pred_area.tolist() == [7, 11]  # includes the faces true -1
    assert ov.roof_area == 21


def test_overlap_table_against_loops():
    rng = np.random.default_rng(3)
    truth = rng.choice([-1, 0, 4, 7, 1000], 500)
    pred = rng.choice([-1, 3, 2**40], 500)
    area = rng.random(500)
    ov = overlap_table(truth, pred, area)
    for i, g in enumerate(ov.truth_ids):
        assert ov.truth_area[i] == pytest.approx(area[truth == g].sum(), rel=1e-12)
        for j, p in enumerate(ov.pred_ids):
            assert ov.table[i, j] == pytest.approx(area[(truth == g) & (pred == p)].sum(), rel=1e-12, abs=0)
    for j, p in enumerate(ov.pred_ids):
        assert ov.pred_area[j] == pytest.approx(area[pred == p].sum(), rel=1e-12)


def test_overlap_table_empty_and_all_none():
    ov = overlap_table(np.zeros(0, int), np.zeros(0, int), np.zeros(0))
    assert ov.table.shape == (0, 0) and ov.roof_area == 0
    ov = overlap_table([-1, -1], [-1, 3], [1.0, 2.0])
    assert ov.table.shape == (0, 1) and ov.pred_area.tolist() == [2.0]


@pytest.mark.parametrize(
    "truth, pred, area",
    [
        ([0, 1], [0], [1, 1]),  # length mismatch
        ([0, -2], [0, 0], [1, 1]),  # ids below -1
        ([0.0, 1.0], [0, 0], [1, 1]),  # float labels
        ([0, 1], [0, 0], [1, -1]),  # negative area
        ([0, 1], [0, 0], [1, np.nan]),
        ([[0, 1]], [[0, 0]], [[1, 1]]),  # not 1-D
    ],
)
def test_overlap_table_rejects_bad_input(truth, pred, area):
    with pytest.raises(ValueError):
        overlap_table(np.asarray(truth), np.asarray(pred), np.asarray(area, float))


# --- plane scores -------------------------------------------------------------------

PERFECT = faces((0, 4), (1, 3), (2, 5), (-1, 2))


def test_perfect_match():
    s = scores(PERFECT, PERFECT)
    assert (s["tp"], s["fn"], s["fp"]) == (3, 0, 0)
    assert s["completeness"] == s["correctness"] == s["quality"] == 1.0
    assert s["relations"] == relations({"1:1": 3})
    assert s["accuracy"] == 1.0
    assert s["matches"] == [
        {"truth": 0, "pred": 0, "overlap": 4.0},
        {"truth": 1, "pred": 1, "overlap": 3.0},
        {"truth": 2, "pred": 2, "overlap": 5.0},
    ]
    assert rand_index(PERFECT, PERFECT, np.ones(PERFECT.size)) == 1.0


def test_permuted_labels_score_as_perfect():
    mapping = {-1: -1, 0: 17, 1: 5, 2: 9}
    pred = np.array([mapping[x] for x in PERFECT])
    s = scores(PERFECT, pred)
    assert (s["tp"], s["fn"], s["fp"]) == (3, 0, 0)
    assert s["completeness"] == s["correctness"] == s["quality"] == s["accuracy"] == 1.0
    assert s["relations"] == relations({"1:1": 3})
    assert [(m["truth"], m["pred"]) for m in s["matches"]] == [(0, 17), (1, 5), (2, 9)]
    assert [p["matched"] for p in s["truth_planes"]] == [17, 5, 9]
    assert [p["id"] for p in s["pred_planes"]] == [5, 9, 17]
    assert [p["matched"] for p in s["pred_planes"]] == [1, 2, 0]
    assert rand_index(PERFECT, pred, np.ones(PERFECT.size)) == 1.0


def test_split_plane_is_one_match_one_false_positive_and_1_to_m():
    truth = faces((0, 10))
    pred = faces((4, 7), (8, 3))
    s = scores(truth, pred)
    assert (s["tp"], s["fn"], s["fp"]) == (1, 0, 1)
    assert (s["completeness"], s["correctness"], s["quality"]) == (1.0, 0.5, 0.5)
    assert s["relations"] == relations({"1:M": 1})
    assert s["relation_groups"] == [{"kind": "1:M", "truth": [0], "pred": [4, 8]}]
    assert s["accuracy"] == 0.7
    assert s["truth_planes"] == [{"id": 0, "area": 10.0, "best": 4, "share": 0.7, "matched": 4}]
    assert s["pred_planes"] == [
        {"id": 4, "area": 7.0, "best": 0, "share": 1.0, "matched": 0},
        {"id": 8, "area": 3.0, "best": 0, "share": 1.0, "matched": None},
    ]


def test_merged_planes_are_one_match_one_false_negative_and_n_to_1():
    truth = faces((0, 6), (1, 4))
    pred = faces((3, 10))
    s = scores(truth, pred)
    assert (s["tp"], s["fn"], s["fp"]) == (1, 1, 0)
    assert (s["completeness"], s["correctness"], s["quality"]) == (0.5, 1.0, 0.5)
    assert s["relations"] == relations({"N:1": 1})
    assert s["matches"] == [{"truth": 0, "pred": 3, "overlap": 6.0}]
    assert s["accuracy"] == 0.6
    assert [p["best"] for p in s["truth_planes"]] == [3, 3]
    assert [p["matched"] for p in s["truth_planes"]] == [3, None]


def test_missed_plane_is_false_negative_and_1_to_0():
    truth = faces((0, 4), (1, 3))
    pred = faces((0, 4), (-1, 3))
    s = scores(truth, pred)
    assert (s["tp"], s["fn"], s["fp"]) == (1, 1, 0)
    assert (s["completeness"], s["correctness"], s["quality"]) == (0.5, 1.0, 0.5)
    assert s["relations"] == relations({"1:1": 1, "1:0": 1})
    assert s["accuracy"] == 4 / 7
    assert s["truth_planes"][1] == {"id": 1, "area": 3.0, "best": None, "share": 0.0, "matched": None}


def test_spurious_plane_is_false_positive_and_0_to_1():
    truth = faces((0, 4), (-1, 3))
    pred = faces((0, 4), (5, 3))
    s = scores(truth, pred)
    assert (s["tp"], s["fn"], s["fp"]) == (1, 0, 1)
    assert (s["completeness"], s["correctness"], s["quality"]) == (1.0, 0.5, 0.5)
    assert s["relations"] == relations({"1:1": 1, "0:1": 1})
    assert s["relation_groups"][-1] == {"kind": "0:1", "truth": [], "pred": [5]}
    assert s["accuracy"] == 4 / 7
    # faces that are -1 in both labellings do not count
    s2 = scores(np.r_[truth, -1, -1], np.r_[pred, -1, -1])
    assert s2["accuracy"] == 4 / 7


def test_n_to_m_group():
    # A = 10 faces, B = 10 faces; X = 6 of A, Y = 4 of A + 4 of B, Z = 6 of B
    truth = faces((0, 10), (1, 10))
    pred = faces((10, 6), (11, 8), (12, 6))
    s = scores(truth, pred)
    assert (s["tp"], s["fn"], s["fp"]) == (2, 0, 1)
    assert s["quality"] == 2 / 3
    assert s["relations"] == relations({"N:M": 1})
    assert s["relation_groups"] == [{"kind": "N:M", "truth": [0, 1], "pred": [10, 11, 12]}]
    assert [(m["truth"], m["pred"]) for m in s["matches"]] == [(0, 10), (1, 12)]
    assert s["accuracy"] == 12 / 20
    # Y shares 4 with A (0.4 of A, 0.5 of Y) and B; at relation 0.6 it relates to neither
    s = scores(truth, pred, relation=0.6)
    assert s["relations"] == relations({"1:1": 2, "0:1": 1})


def test_relation_uses_either_planes_area():
    # a small predicted plane lying entirely inside a large true one relates
    # (share 1.0 of its own area) though it is only 1/20 of the true plane
    truth = faces((0, 20))
    pred = faces((1, 19), (2, 1))
    s = scores(truth, pred)
    assert s["relations"] == relations({"1:M": 1})


def test_low_overlap_threshold_is_resolved_one_to_one():
    # at overlap 0.3 all four pairs qualify; greedily the two of area 6 win
    truth = faces((0, 10), (1, 10))
    pred = faces((5, 6), (6, 4), (5, 4), (6, 6))
    s = scores(truth, pred, overlap=0.3)
    assert [(m["truth"], m["pred"]) for m in s["matches"]] == [(0, 5), (1, 6)]
    assert (s["tp"], s["fn"], s["fp"]) == (2, 0, 0)
    # a tie at overlap 0.5: the 5/5 split matches only one half (the lower id)
    s = scores(faces((0, 10)), faces((3, 5), (4, 5)))
    assert [(m["truth"], m["pred"]) for m in s["matches"]] == [(0, 3)]
    assert (s["tp"], s["fp"]) == (1, 1)


def test_chosen_areas_weight_everything():
    truth = np.array([0, 0, 1])
    pred = np.array([0, 1, 1])
    s = scores(truth, pred, [1.0, 3.0, 4.0])
    # plane 0 (area 4) shares 1 with pred 0 (area 1), 3 with pred 1 (area 7): 3 < 3.5 -> no match
    # plane 1 (area 4) shares 4 with pred 1: 4 >= 2 and 4 >= 3.5 -> match
    assert [(m["truth"], m["pred"]) for m in s["matches"]] == [(1, 1)]
    assert s["accuracy"] == 4 / 8


def test_large_planes_are_scored_alone():
    # true 0 (8) matched by pred 10 (8); true 1 (6) missed; true 2 (2) matched by pred 12 (2);
    # pred 13 (7) and pred 14 (1) spurious
    truth = faces((0, 8), (1, 6), (2, 2), (-1, 8))
    pred = faces((10, 8), (-1, 6), (12, 2), (13, 7), (14, 1))
    s = scores(truth, pred, large_plane_area=5.0)
    assert (s["completeness"], s["correctness"], s["quality"]) == (2 / 3, 0.5, 0.4)
    assert s["large"] == {
        "area": 5.0,
        "n_truth": 2,
        "n_pred": 2,
        "tp_truth": 1,
        "tp_pred": 1,
        "fn": 1,
        "fp": 1,
        "completeness": 0.5,
        "correctness": 0.5,
        "quality": pytest.approx(1 / 3, rel=1e-15),
    }
    # strictly greater: a plane of exactly the threshold area is not large
    s = scores(truth, pred, large_plane_area=6.0)
    assert (s["large"]["n_truth"], s["large"]["n_pred"]) == (1, 2)


def test_large_plane_counts_its_match_to_a_small_one():
    # true 0 (12) matched by pred 1 (7); with threshold 10 only the true plane is large
    truth = faces((0, 12))
    pred = faces((1, 7), (-1, 5))
    s = scores(truth, pred, large_plane_area=10.0)
    large = s["large"]
    assert (large["n_truth"], large["tp_truth"], large["n_pred"], large["tp_pred"]) == (1, 1, 0, 0)
    assert large["completeness"] == large["correctness"] == large["quality"] == 1.0


def test_empty_sides():
    s = scores([-1, -1], [-1, -1])
    assert (s["n_truth"], s["n_pred"]) == (0, 0)
    assert s["completeness"] == s["correctness"] == s["quality"] == s["accuracy"] == 1.0
    assert s["relations"] == NONE
    assert s["large"]["quality"] == 1.0
    s = scores([-1, -1], [3, 3])
    assert (s["completeness"], s["correctness"], s["quality"], s["accuracy"]) == (1.0, 0.0, 0.0, 0.0)
    s = scores([2, 2], [-1, -1])
    assert (s["completeness"], s["correctness"], s["quality"], s["accuracy"]) == (0.0, 1.0, 0.0, 0.0)
    s = scores(np.zeros(0, int), np.zeros(0, int))
    assert s["quality"] == 1.0 and s["relation_groups"] == []


def test_normal_errors_of_matched_pairs():
    truth = faces((0, 4), (3, 4), (7, 4), (8, 4))
    pred = faces((1, 4), (2, 4), (5, 4), (-1, 4))  # plane 8 is missed
    t30, t10 = np.radians(30), np.radians(10)
    truth_normals = {0: [0, 0, 1], 3: [0, 1, 0], 7: [1, 0, 0], 8: [0, 0, 1]}
    # pred 1 flipped (0 deg), pred 2 tilted by 30 deg, pred 5 by 10 deg, not unit length
    pred_normals = np.zeros((6, 3))
    pred_normals[1] = [0, 0, -2]
    pred_normals[2] = [0, np.cos(t30), np.sin(t30)]
    pred_normals[5] = 3 * np.array([-np.cos(t10), np.sin(t10), 0])
    s = scores(truth, pred, truth_normals=truth_normals, pred_normals=pred_normals)
    got = [(e["truth"], e["pred"], e["angle_deg"]) for e in s["normal_errors"]]
    assert [g[:2] for g in got] == [(0, 1), (3, 2), (7, 5)]
    assert [g[2] for g in got] == pytest.approx([0.0, 30.0, 10.0], abs=1e-12)
    assert s["normal_error_median"] == pytest.approx(10.0, abs=1e-12)
    assert s["normal_error_p90"] == pytest.approx(26.0, abs=1e-12)  # 10 + 0.8 * (30 - 10)


def test_normal_errors_absent_or_incomplete():
    s = scores(PERFECT, PERFECT)
    assert s["normal_errors"] == [] and s["normal_error_median"] is None and s["normal_error_p90"] is None
    normals = {0: [0, 0, 1], 1: [0, 1, 0]}  # plane 2 missing
    with pytest.raises(ValueError):
        scores(PERFECT, PERFECT, truth_normals=normals, pred_normals=normals)
    with pytest.raises(ValueError):
        scores(PERFECT, PERFECT, truth_normals=normals)
    with pytest.raises(ValueError):
        scores(PERFECT, PERFECT, truth_normals=np.zeros((3, 3)), pred_normals=np.eye(3))
    s = scores([0, 0], [-1, -1], truth_normals={0: [0, 0, 1]}, pred_normals={})
    assert s["normal_errors"] == [] and s["normal_error_median"] is None


@pytest.mark.parametrize("kw", [{"overlap": 0.0}, {"overlap": 1.5}, {"relation": 0.0}, {"relation": -0.1}])
def test_plane_scores_rejects_bad_thresholds(kw):
    with pytest.raises(ValueError):
        scores(PERFECT, PERFECT, **kw)


def test_plane_scores_thresholds_have_no_defaults():
    with pytest.raises(TypeError):
        plane_scores(PERFECT, PERFECT, np.ones(PERFECT.size))


# --- Rand index ---------------------------------------------------------------------


def brute_rand_index(truth, pred, area):
    w = np.outer(area, area)
    same_t = truth[:, None] == truth[None, :]
    same_p = pred[:, None] == pred[None, :]
    return (w * (same_t == same_p)).sum() / w.sum()


def test_rand_index_by_hand():
    assert rand_index([0, 0, 1, 1], [0, 0, 0, 0], np.ones(4)) == 0.5
    assert rand_index([0, 1], [0, 1], [1.0, 3.0]) == 1.0
    # weights: 2 / 3 of the area on face 0
    assert rand_index([0, 1], [5, 5], [2.0, 1.0]) == pytest.approx(5 / 9, rel=1e-15)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rand_index_matches_pairwise_brute_force(seed):
    rng = np.random.default_rng(seed)
    m = 40
    truth = rng.choice([-1, 0, 1, 2, 9], m)
    pred = rng.choice([-1, 3, 7, 2**45], m)  # huge ids take the sorting path
    area = rng.random(m)
    assert rand_index(truth, pred, area) == pytest.approx(brute_rand_index(truth, pred, area), rel=1e-12)
    assert rand_index(pred, truth, area) == pytest.approx(rand_index(truth, pred, area), rel=1e-14)


def test_rand_index_identical_up_to_permutation_is_one():
    rng = np.random.default_rng(5)
    truth = rng.integers(-1, 30, 1000)
    perm = rng.permutation(np.arange(-1, 30)) * 7 + 3
    area = rng.random(1000)
    assert rand_index(truth, truth, area) == 1.0
    assert rand_index(truth, perm[truth + 1], area) == 1.0


def test_rand_index_rejects_zero_area():
    with pytest.raises(ValueError):
        rand_index([0, 1], [0, 1], [0.0, 0.0])
    with pytest.raises(ValueError):
        rand_index([0, 1], [0, 1, 2], [1.0, 1.0])


# --- counts -------------------------------------------------------------------------


def test_count_scores_thesis_example():
    manual = [2, 4, 6, 12, 24]
    s = count_scores([2, 4, 5, 12, 24], manual)
    assert (s["detected"], s["manual"], s["n_models"]) == (47, 48, 5)
    assert s["ratio"] == 47 / 48
    assert round(100 * s["ratio"], 2) == 97.92
    assert s["exact"] == 4
    assert s["mean_min_max"] == pytest.approx((4 + 5 / 6) / 5, rel=1e-15)
    # the same totals with errors that cancel: the ratio cannot tell, mean_min_max can
    s = count_scores([3, 4, 7, 12, 21], manual)
    assert s["ratio"] == 47 / 48
    assert s["exact"] == 2
    assert s["mean_min_max"] == pytest.approx((2 / 3 + 1 + 6 / 7 + 1 + 21 / 24) / 5, rel=1e-15)
    json.dumps(s, allow_nan=False)


def test_count_scores_zero_counts():
    s = count_scores([0, 3], [0, 3])
    assert (s["ratio"], s["exact"], s["mean_min_max"]) == (1.0, 2, 1.0)
    s = count_scores([0, 0], [0, 0])
    assert (s["ratio"], s["mean_min_max"]) == (1.0, 1.0)
    s = count_scores([2, 0], [0, 0])
    assert s["ratio"] == float("inf") and s["mean_min_max"] == 0.5
    assert count_scores(np.array([2.0, 3.0]), [2, 3])["exact"] == 2  # whole floats are counts


@pytest.mark.parametrize(
    "detected, manual",
    [([1, 2], [1, 2, 3]), ([1, -1], [1, 1]), ([1, 2], [1, -2]), ([1.5, 2], [1, 2]), ([], []), ([[1]], [[1]])],
)
def test_count_scores_rejects_bad_input(detected, manual):
    with pytest.raises(ValueError):
        count_scores(detected, manual)
