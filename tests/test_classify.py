import numpy as np
import pytest

from rooftops.segment.s5_classify import classify_vertices, kmeans


def blobs(seed=0):
    rng = np.random.default_rng(seed)
    centres = np.array([[0.0, 0.0], [0.0, 0.01], [0.5, 1.0], [1.0, 2.0]])
    x = np.concatenate([c + rng.normal(scale=0.003, size=(500, 2)) for c in centres])
    return np.abs(x)


def test_seeded_and_deterministic():
    x = blobs()
    sharp = np.zeros(len(x), bool)
    a, ca = classify_vertices(x, sharp, clusters=4, merge_tolerance=0, seed=3)
    b, cb = classify_vertices(x, sharp, clusters=4, merge_tolerance=0, seed=3)
    assert np.array_equal(a, b) and np.allclose(ca, cb)
    assert len(ca) == 4
    assert ca[0].sum() <= ca[-1].sum()  # ordered from the flattest cluster


def test_regularisation_merges_close_centres():
    x = blobs()
    sharp = np.zeros(len(x), bool)
    label, centres = classify_vertices(x, sharp, clusters=4, merge_tolerance=0.05, seed=0)
    assert len(centres) == 3  # the two blobs 0.01 apart become one cluster
    assert len(np.unique(label[:1000])) == 1


def test_sharp_vertices_get_no_cluster():
    x = blobs()
    sharp = np.zeros(len(x), bool)
    sharp[::7] = True
    label, _ = classify_vertices(x, sharp, clusters=3, seed=0)
    assert (label[sharp] == -1).all() and (label[~sharp] >= 0).all()


def test_kmeans_finds_separated_clusters_from_any_seed():
    rng = np.random.default_rng(0)
    truth = np.array([[0.0, 0.0], [0.2, 0.05], [0.5, 1.0], [1.0, 2.0], [2.0, 0.5]])
    x = np.concatenate([c + rng.normal(scale=0.01, size=(400, 2)) for c in truth])
    for seed in range(5):
        centres = kmeans(x, 5, seed=seed)
        assert centres.shape == (5, 2)
        # every true centre has a found centre within 3 standard errors of its blob
        d = np.linalg.norm(truth[:, None] - centres[None], axis=2).min(axis=1)
        assert d.max() < 0.01, (seed, d)
    assert np.array_equal(kmeans(x, 5, seed=7), kmeans(x, 5, seed=7))


def test_kmeans_keeps_the_run_of_least_inertia():
    rng = np.random.default_rng(1)
    x = rng.uniform(size=(3000, 2))

    def inertia(c):
        return (np.linalg.norm(x[:, None] - c[None], axis=2).min(axis=1) ** 2).sum()
    # the first of the six runs is the single run of the same seed
    assert inertia(kmeans(x, 6, n_init=6, seed=0)) <= inertia(kmeans(x, 6, seed=0)) + 1e-12
    assert kmeans(x, 1, seed=0) == pytest.approx(x.mean(axis=0)[None], abs=1e-12)
