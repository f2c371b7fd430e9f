import numpy as np

from rooftops.segment.s5_classify import classify_vertices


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
