"""The re-id encoder: input checks, crop geometry, and the committed weights on rendered people."""

import numpy as np
import pytest

from robot_agent.perception.reid import EMBEDDING_DIM, ReidEncoder, cosine
from shared.datasets import CROP_H, CROP_W, Dataset, person_crop
from tests.support.reid_data import ENROL, QUERY, render_reid


@pytest.fixture(scope="module")
def encoder():
    return ReidEncoder()


@pytest.fixture(scope="module")
def roster(tmp_path_factory):
    base = tmp_path_factory.getbasetemp()
    return Dataset(render_reid(base, ENROL), "reid"), Dataset(render_reid(base, QUERY), "reid")


def test_embeddings_are_unit_512d_for_any_crop_size(encoder):
    rng = np.random.default_rng(0)
    crops = [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for h, w in ((128, 64), (40, 17), (300, 160))]
    emb = encoder.embed(crops)
    assert emb.shape == (3, EMBEDDING_DIM) and emb.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(emb, axis=1), 1.0, rtol=1e-5)
    np.testing.assert_allclose(encoder.embed(np.stack([crops[0]]))[0], emb[0], atol=1e-5)
    assert encoder.embed([]).shape == (0, EMBEDDING_DIM)


@pytest.mark.parametrize("bad, message", [
    (np.zeros((1, 128, 64, 3), np.float32), "uint8"),
    (np.zeros((1, 128, 64), np.uint8), "shape"),
    (np.zeros((1, 128, 64, 4), np.uint8), "shape"),
    ([np.zeros((1, 64, 3), np.uint8)], "shape"),
    (np.zeros((128, 64, 3), np.uint8), "batch"),
])
def test_embed_rejects_bad_crops(encoder, bad, message):
    with pytest.raises(ValueError, match=message):
        encoder.embed(bad)


def test_missing_weights_say_how_to_train(tmp_path):
    with pytest.raises(FileNotFoundError, match="train_reid"):
        ReidEncoder(tmp_path / "none.onnx")


def test_person_crop_grows_the_box_pads_it_to_one_by_two_and_resizes():
    frame = np.zeros((120, 160, 3), np.uint8)
    frame[20:60, 70:90] = 200  # a 20 x 40 person
    c = person_crop(frame, (70, 20, 89, 59))
    assert c.shape == (CROP_H, CROP_W, 3)
    lit = np.nonzero(c[..., 0] > 100)
    # The box fills the crop but for the 8 % margin on each side.
    assert lit[0].min() == pytest.approx(0.08 / 1.16 * CROP_H, abs=2)
    assert lit[1].max() == pytest.approx((1 - 0.08 / 1.16) * CROP_W, abs=2)
    edge = person_crop(frame, (0, 0, 9, 59))  # hangs off the frame: padded black
    assert edge.shape == (CROP_H, CROP_W, 3) and not edge[:, :8].any()
    with pytest.raises(ValueError, match="empty box"):
        person_crop(frame, (10, 10, 5, 20))


def test_cosine():
    assert cosine([1, 0], [0, 2]) == pytest.approx(0.0)
    assert cosine([1, 1], [2, 2]) == pytest.approx(1.0)
    assert cosine(np.eye(3), np.eye(3)[:2]).shape == (3, 2)


def test_a_worker_is_nearest_to_their_own_enrolment_photos(encoder, roster):
    enrol, query = roster
    e = encoder.embed(enrol.arrays["crops"])
    q = encoder.embed(query.arrays["crops"])
    enrol_ids = np.array([lab["identity"] for lab in enrol.labels])
    workers = [i for i, lab in enumerate(query.labels) if lab["role"]]
    nearest = enrol_ids[np.argmax(cosine(q[workers], e), axis=1)]
    truth = np.array([query.labels[i]["identity"] for i in workers])
    assert np.mean(nearest == truth) >= 0.8


@pytest.mark.parametrize("pool", ["avg", "avgmax"])
def test_reid_net_pools_to_512d(pool):
    import torch

    from robot_agent.perception.train_reid import ReidNet

    net = ReidNet(pool=pool).eval()
    with torch.no_grad():
        assert net(torch.rand(2, 3, 128, 64)).shape == (2, EMBEDDING_DIM)
    with pytest.raises(ValueError, match="pool"):
        ReidNet(pool="median")
