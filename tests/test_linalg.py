"""Rank-one updates: Sherman-Morrison and the determinant lemma against dense linear algebra."""
import torch

from rce.linalg import rank_one_apply, rank_one_inverse, rank_one_logabsdet, rank_one_matrix


def test_sherman_morrison_matches_dense_inverse():
    g = torch.Generator().manual_seed(0)
    for n in (2, 3, 8):
        w = torch.rand(16, n, generator=g, dtype=torch.float64) * 2  # RCE: non-negative
        r = torch.rand(16, n, generator=g, dtype=torch.float64) * 2
        M = rank_one_matrix(w, r)
        assert torch.allclose(rank_one_inverse(w, r), torch.linalg.inv(M), atol=1e-12)
        assert torch.allclose(rank_one_inverse(w, r) @ M, torch.eye(n, dtype=M.dtype).expand_as(M), atol=1e-12)


def test_rank_one_apply_and_logdet():
    g = torch.Generator().manual_seed(1)
    w, r, x = (torch.randn(10, 5, generator=g, dtype=torch.float64) for _ in range(3))
    M = rank_one_matrix(w, r)
    assert torch.allclose(rank_one_apply(w, r, x), (M @ x[..., None]).squeeze(-1))
    assert torch.allclose(rank_one_logabsdet(w, r), torch.linalg.slogdet(M).logabsdet)
