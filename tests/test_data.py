"""Datasets: determinism, the cache key (noise as a float), checksums and regeneration."""
import numpy as np
import torch

from bench.domains.data import generate, load_or_generate
from bench.domains import build_domain


def _same(a, b):
    return all(torch.equal(getattr(a, k), getattr(b, k)) for k in ("x", "u", "x_next", "s", "s_next"))


def test_same_seed_same_data_other_seed_other_data():
    d = build_domain("planar", {}, 1.0)
    a, b, c = generate(d, 64, 5), generate(d, 64, 5), generate(d, 64, 6)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["s"], c["s"])
    assert a["x"].dtype == np.uint8 and a["x"].shape == (64, 1, 40, 40)
    # x_next is the image of s_next
    assert np.array_equal(a["x_next"][:, 0], np.rint(d.render(a["s_next"]) * 255).astype(np.uint8))


def test_cache_is_keyed_by_noise_split_and_reused(tmp_path):
    d0, d2 = build_domain("planar", {}, 0.0), build_domain("planar", {}, 2.0)
    a = load_or_generate(d0, 32, 1, "train", tmp_path)
    b = load_or_generate(d2, 32, 1, "train", tmp_path)
    t = load_or_generate(d0, 32, 1, "test", tmp_path)
    assert len(list((tmp_path / "planar").glob("*.npz"))) == 3
    assert not torch.equal(a.s_next, b.s_next) and not torch.equal(a.s, t.s)
    again = load_or_generate(d0, 32, 1, "train", tmp_path)
    assert _same(a, again)
    # noise 2 and 2.0 are the same level: one cache entry
    load_or_generate(build_domain("planar", {}, 2), 32, 1, "train", tmp_path)
    assert len(list((tmp_path / "planar").glob("*.npz"))) == 3


def test_corrupt_cache_is_detected_and_regenerated(tmp_path, caplog):
    d = build_domain("planar", {}, 0.0)
    a = load_or_generate(d, 32, 1, "train", tmp_path)
    (path,) = (tmp_path / "planar").glob("*.npz")
    path.write_bytes(path.read_bytes()[:-100])  # truncate
    with caplog.at_level("WARNING"):
        b = load_or_generate(d, 32, 1, "train", tmp_path)
    assert "checksum" in caplog.text and _same(a, b)
    b2 = load_or_generate(d, 32, 1, "train", tmp_path)  # and the regenerated file is good
    assert _same(a, b2)


def test_more_steps_keep_the_triples_and_chain_the_frames():
    """env.rollout_steps: the triples are those of steps 1 (same seed); each further
    observation is the true state after its action, and two-frame stacks overlap by a frame."""
    planar = build_domain("planar", {}, 1.0)
    one, three = generate(planar, 16, 4), generate(planar, 16, 4, steps=3)
    assert all(np.array_equal(one[k], three[k]) for k in one)
    assert three["x_more"].shape == (16, 2, 1, 40, 40) and three["u_more"].shape == (16, 2, 2)
    assert not np.array_equal(three["x_more"][:, 0], three["x_more"][:, 1])
    pendulum = build_domain("pendulum", {}, 0.0)      # no noise: the states can be replayed
    a = generate(pendulum, 4, 2, steps=3)
    assert np.array_equal(a["x_more"][:, 0, 0], a["x_next"][:, 1])      # older frame = newer before
    assert np.array_equal(a["x_more"][:, 1, 0], a["x_more"][:, 0, 1])
    rng = np.random.default_rng(0)
    s2 = pendulum.step(a["s_next"], a["u_more"][:, 0], rng)
    s3 = pendulum.step(s2, a["u_more"][:, 1], rng)
    assert np.array_equal(a["x_more"][:, 1, 1], np.rint(pendulum.render(s3) * 255).astype(np.uint8))


def test_more_steps_have_their_own_cache_entry_and_batches(tmp_path):
    d = build_domain("planar", {}, 0.0)
    pairs = load_or_generate(d, 32, 1, "train", tmp_path)
    more = load_or_generate(d, 32, 1, "train", tmp_path, steps=3)
    assert len(list((tmp_path / "planar").glob("*.npz"))) == 2
    assert pairs.steps == 1 and pairs.x_more is None and more.steps == 3
    again = load_or_generate(d, 32, 1, "train", tmp_path, steps=3)
    assert _same(more, again) and torch.equal(more.x_more, again.x_more)
    batch = more.resident(torch.device("cpu")).batch(torch.tensor([3, 5]), torch.device("cpu"))
    assert batch["x_more"].shape == (2, 2, 1, 40, 40) and batch["x_more"].dtype == torch.float32
    assert torch.equal(batch["u_more"], more.u_more[[3, 5]])
    assert "x_more" not in pairs.batch(torch.tensor([0]), torch.device("cpu"))
