"""The closed-form Gaussian terms of the RCE and E2C losses against independent estimates."""
import math

import torch
from torch.distributions import MultivariateNormal, Normal

from rce.gaussian import (
    bce_with_logits_sum,
    entropy_diag,
    kl_diag,
    kl_diag_std_normal,
    kl_rank_one_to_diag,
    log_prob_diag,
)
from rce.linalg import rank_one_logabsdet, rank_one_matrix


def _diag(n=3, batch=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    mean = torch.randn(batch, n, generator=g, dtype=torch.float64)
    logvar = 0.5 * torch.randn(batch, n, generator=g, dtype=torch.float64)
    return mean, logvar, g


def test_kl_diag_matches_monte_carlo():
    mq, lq, g = _diag(seed=1)
    mp, lp, _ = _diag(seed=2)
    n = 400_000
    z = mq + torch.exp(0.5 * lq) * torch.randn(n, *mq.shape, generator=g, dtype=torch.float64)
    mc = (log_prob_diag(z, mq, lq) - log_prob_diag(z, mp, lp)).mean(0)
    closed = kl_diag(mq, lq, mp, lp)
    se = (log_prob_diag(z, mq, lq) - log_prob_diag(z, mp, lp)).std(0) / math.sqrt(n)
    assert torch.all((mc - closed).abs() < 5 * se + 1e-9), (mc, closed)
    assert torch.all(closed > 0)


def test_kl_diag_is_zero_for_equal_and_matches_std_normal():
    m, lv, _ = _diag()
    assert torch.allclose(kl_diag(m, lv, m, lv), torch.zeros(len(m), dtype=m.dtype), atol=1e-12)
    zeros = torch.zeros_like(m)
    assert torch.allclose(kl_diag_std_normal(m, lv), kl_diag(m, lv, zeros, zeros))


def test_entropy_and_log_prob_match_monte_carlo_and_torch():
    m, lv, g = _diag(seed=3)
    n = 400_000
    z = m + torch.exp(0.5 * lv) * torch.randn(n, *m.shape, generator=g, dtype=torch.float64)
    mc = -log_prob_diag(z, m, lv).mean(0)
    se = log_prob_diag(z, m, lv).std(0) / math.sqrt(n)
    assert torch.all((mc - entropy_diag(lv)).abs() < 5 * se)
    ref = Normal(m, torch.exp(0.5 * lv))
    assert torch.allclose(entropy_diag(lv), ref.entropy().sum(-1))
    assert torch.allclose(log_prob_diag(z[:5], m, lv), ref.log_prob(z[:5]).sum(-1))


def test_e2c_full_covariance_kl_matches_torch_distributions():
    g = torch.Generator().manual_seed(4)
    batch, n = 5, 4
    v = torch.randn(batch, n, generator=g, dtype=torch.float64)
    r = torch.randn(batch, n, generator=g, dtype=torch.float64) * 0.3
    A = rank_one_matrix(v, r)
    mean_q = torch.randn(batch, n, generator=g, dtype=torch.float64)
    logvar0 = 0.4 * torch.randn(batch, n, generator=g, dtype=torch.float64)
    mean_p = torch.randn(batch, n, generator=g, dtype=torch.float64)
    logvar_p = 0.4 * torch.randn(batch, n, generator=g, dtype=torch.float64)
    C = A @ torch.diag_embed(torch.exp(logvar0)) @ A.transpose(-1, -2)
    q = MultivariateNormal(mean_q, covariance_matrix=C)
    p = MultivariateNormal(mean_p, covariance_matrix=torch.diag_embed(torch.exp(logvar_p)))
    expected = torch.distributions.kl_divergence(q, p)
    got = kl_rank_one_to_diag(mean_q, A, logvar0, rank_one_logabsdet(v, r), mean_p, logvar_p)
    assert torch.allclose(got, expected, rtol=1e-9, atol=1e-9)
    # with A = I it reduces to the diagonal KL
    eye_A = rank_one_matrix(torch.zeros_like(v), r)
    diag = kl_rank_one_to_diag(mean_q, eye_A, logvar0, torch.zeros(batch, dtype=v.dtype), mean_p, logvar_p)
    assert torch.allclose(diag, kl_diag(mean_q, logvar0, mean_p, logvar_p))


def test_bce_sums_over_pixels():
    g = torch.Generator().manual_seed(5)
    logits = torch.randn(3, 1, 4, 4, generator=g)
    target = (torch.rand(3, 1, 4, 4, generator=g) > 0.5).float()
    p = torch.sigmoid(logits)
    ref = -(target * torch.log(p) + (1 - target) * torch.log(1 - p)).flatten(1).sum(-1)
    assert torch.allclose(bce_with_logits_sum(logits, target), ref, atol=1e-5)


def test_encoder_log_variances_are_bounded_by_design():
    """Huge encoder outputs give log-variances inside (-limit, limit), so exp(+-logvar) in the
    loss stays finite; small ones are nearly unchanged (a soft bound, not a clamp)."""
    from omegaconf import OmegaConf

    from rce.gaussian import LOGVAR_LIMIT, bounded_logvar
    from rce.model import RCE

    raw = torch.tensor([-1e6, -50.0, -3.0, 0.0, 3.0, 50.0, 1e6])
    out = bounded_logvar(raw)
    assert (out.abs() < LOGVAR_LIMIT + 1e-6).all() and torch.all(out[1:] >= out[:-1])
    assert torch.allclose(out[2:5], raw[2:5], rtol=0.031)
    raw.requires_grad_(True)
    bounded_logvar(raw).sum().backward()
    assert (raw.grad[1:-1] > 0).all()                  # no flat region short of the limit
    net = OmegaConf.create({"kind": "mlp", "encoder_hidden": [8], "decoder_hidden": [8]})
    tr = OmegaConf.create({"l1": 8, "l2": 4, "l3": 8, "l5": 8, "l6": 8})
    model = RCE(obs_shape=(1, 4, 4), n_u=1, n_z=2, net=net, transition=tr)
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(1e4)                               # an exploded network
    x = torch.rand(16, 1, 4, 4)
    for logvar in (model.encoder(x)[1], model.backward_encoder(x, torch.randn(16, 2))[1]):
        assert (logvar.abs() <= LOGVAR_LIMIT).all()
        assert torch.isfinite(torch.exp(logvar)).all() and torch.isfinite(torch.exp(-logvar)).all()
