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


def test_logabsdet_of_an_exactly_singular_update_is_finite_and_floored():
    from rce.linalg import LOGABSDET_FLOOR

    # signed w, r (E2C's): 1 + r^T w can be 0.0 exactly in floating point (a bf16 run hit it)
    w = torch.tensor([[1.0, 0.5, 0.0], [0.25, -2.0, 1.0]], dtype=torch.float64, requires_grad=True)
    r = torch.tensor([[-0.5, -1.0, 3.0], [1.0, 0.5, 0.5]], dtype=torch.float64)
    out = rank_one_logabsdet(w, r)
    assert 1.0 + float((r[0] * w[0]).sum()) == 0.0 and torch.isfinite(out).all()
    assert out[0] == torch.log(torch.tensor(LOGABSDET_FLOOR, dtype=torch.float64))
    out.sum().backward()
    assert torch.isfinite(w.grad).all() and torch.all(w.grad[0] == 0)
    # above the floor, the value is the unfloored one, bit for bit
    assert out[1] == torch.log(torch.abs(1.0 + (r[1] * w[1]).sum()))
    dense = torch.eye(3, dtype=torch.float64) + w[1, :, None] * r[1, None, :]
    assert torch.isclose(out[1], torch.linalg.slogdet(dense).logabsdet, rtol=1e-12)
