"""latent_r2: the affine read-out of the state from the latent means."""
import torch

from bench.metrics.evaluate import linear_r2


def test_linear_r2_is_one_for_an_affine_embedding_and_low_for_noise():
    g = torch.Generator().manual_seed(0)
    s = torch.rand(400, 2, generator=g, dtype=torch.float64) * 40
    z = s @ torch.tensor([[0.3, -1.0], [2.0, 0.5]], dtype=torch.float64) + 7.0
    assert abs(linear_r2(z, s) - 1.0) < 1e-9
    noise = torch.randn(400, 2, generator=g, dtype=torch.float64)
    assert linear_r2(noise, s) < 0.05
    # a folded (non-affine) map keeps less than all of the state
    folded = torch.stack([torch.sin(s[:, 0] / 3), s[:, 1]], 1)
    assert 0.3 < linear_r2(folded, s) < 0.7


def test_linear_r2_matches_least_squares_and_is_reproducible():
    g = torch.Generator().manual_seed(1)
    z = torch.randn(300, 3, generator=g, dtype=torch.float64)
    s = z @ torch.randn(3, 2, generator=g, dtype=torch.float64) + 0.5 * torch.randn(300, 2, generator=g, dtype=torch.float64)
    design = torch.cat([z, torch.ones(300, 1, dtype=z.dtype)], 1)
    resid = s - design @ torch.linalg.lstsq(design, s).solution
    expected = float((1 - (resid**2).sum(0) / ((s - s.mean(0)) ** 2).sum(0)).mean())
    assert abs(linear_r2(z, s) - expected) < 1e-12
    assert linear_r2(z, s) == linear_r2(z.clone(), s.clone())
