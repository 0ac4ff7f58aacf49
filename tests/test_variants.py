"""The models' named variants (model.params.variant), each checked against a hand computation on
fixed inputs: the hypotheses for the paper's E2C numbers (issue: the noise claim)."""
import numpy as np
import pytest
import torch

from baselines.e2c import E2C, VARIANTS as E2C_VARIANTS
from rce.gaussian import kl_rank_one_to_diag, kl_rank_one_to_diag_public
from rce.linalg import rank_one_logabsdet, rank_one_matrix
from rce.model import RCE, VARIANTS as RCE_VARIANTS
from tests.test_models import NET, SHAPE, TRANS, _batch


def public_port_kl(mu_0, logvar_0, v, r, mu_1, logvar_1):
    """tung-nd/E2C-pytorch normal.py NormalDistribution.KL_divergence, per sample, in numpy
    (their torch.mean over the batch left out): the formula as printed there."""
    s0, s1 = np.exp(logvar_0), np.exp(logvar_1)
    k = mu_0.shape[1]
    return 0.5 * (((s0 + 2 * s0 * v * r) / s1).sum(1) + (r**2 * s0).sum(1) * (v**2 / s1).sum(1)
                  + ((mu_1 - mu_0) ** 2 / s1).sum(1) - k
                  + 2 * ((logvar_1 - logvar_0).sum(1) - np.log(1 + (v * r).sum(1))))


def exact_kl(mu_0, logvar_0, v, r, mu_1, logvar_1):
    """KL(N(mu_0, A S0 A^T) || N(mu_1, S1)) by dense linear algebra (numpy), per sample."""
    out = []
    for m0, l0, vv, rr, m1, l1 in zip(mu_0, logvar_0, v, r, mu_1, logvar_1):
        A = np.eye(len(m0)) + np.outer(vv, rr)
        C = A @ np.diag(np.exp(l0)) @ A.T
        S1 = np.diag(np.exp(l1))
        d = m1 - m0
        out.append(0.5 * (np.trace(np.linalg.solve(S1, C)) + d @ np.linalg.solve(S1, d) - len(m0)
                          + np.linalg.slogdet(S1)[1] - np.linalg.slogdet(C)[1]))
    return np.array(out)


def fixed_inputs():
    g = np.random.default_rng(3)
    mu_0, mu_1 = g.normal(size=(5, 3)), g.normal(size=(5, 3))
    logvar_0, logvar_1 = g.normal(scale=0.5, size=(5, 3)), g.normal(scale=0.5, size=(5, 3))
    v, r = g.uniform(0.0, 0.5, size=(5, 3)), g.uniform(0.0, 0.5, size=(5, 3))   # 1 + v.r > 0
    return mu_0, logvar_0, v, r, mu_1, logvar_1


def torch_kl(fn, mu_0, logvar_0, v, r, mu_1, logvar_1):
    t = lambda a: torch.as_tensor(a, dtype=torch.float64)   # noqa: E731
    vt, rt = t(v), t(r)
    return fn(t(mu_0), rank_one_matrix(vt, rt), t(logvar_0), rank_one_logabsdet(vt, rt), t(mu_1),
              t(logvar_1)).numpy()


def test_the_exact_kl_is_the_dense_kl_and_the_public_one_is_the_ports_formula():
    inputs = fixed_inputs()
    np.testing.assert_allclose(torch_kl(kl_rank_one_to_diag, *inputs), exact_kl(*inputs), rtol=1e-10)
    public = torch_kl(kl_rank_one_to_diag_public, *inputs)
    np.testing.assert_allclose(public, public_port_kl(*inputs), rtol=1e-10)
    mu_0, logvar_0, v, r, mu_1, logvar_1 = inputs
    # the difference is the variance ratio counted once more: 1/2 sum(logvar_1 - logvar_0)
    np.testing.assert_allclose(public - exact_kl(*inputs), 0.5 * (logvar_1 - logvar_0).sum(1),
                               rtol=1e-9, atol=1e-12)


def seeded_loss(model, batch, seed=0):
    torch.manual_seed(seed)
    return model.loss(batch)


def pair(cls, variant, **kwargs):
    torch.manual_seed(0)
    base = cls(SHAPE, 2, 3, NET, TRANS, **kwargs)
    other = cls(SHAPE, 2, 3, NET, TRANS, variant=variant, **kwargs)
    other.load_state_dict(base.state_dict())
    return base, other


def test_e2c_public_kl_adds_lambda_times_half_the_log_variance_ratio():
    base, public = pair(E2C, "public_kl", kl_lambda=0.25)
    batch = _batch()
    loss, terms = seeded_loss(base, batch)
    loss_p, terms_p = seeded_loss(public, batch)
    (_, mu1), (_, logvar1) = base.encode_pair(batch["x"], batch["x_next"])
    (_, _), (logvar0, _) = base.encode_pair(batch["x"], batch["x_next"])
    ratio = 0.5 * (logvar1 - logvar0).sum(-1)
    torch.testing.assert_close(terms_p["kl_transition"], terms["kl_transition"] + ratio.mean())
    torch.testing.assert_close(loss_p, loss + 0.25 * ratio.mean())


def test_e2c_decode_mean_decodes_the_transition_mean():
    base, variant = pair(E2C, "decode_mean")
    batch = _batch()
    _, terms = seeded_loss(variant, batch)
    torch.manual_seed(0)                                   # the same noise draws, by hand
    (mu0, mu1), (logvar0, logvar1) = base.encode_pair(batch["x"], batch["x_next"])
    z0 = mu0 + torch.exp(0.5 * logvar0) * torch.randn_like(mu0)
    v, r, B, o = base.transition(z0)
    mean_hat = ((torch.eye(3) + v[:, :, None] * r[:, None, :]) @ mu0[..., None]).squeeze(-1) \
        + (B @ batch["u"][..., None]).squeeze(-1) + o
    bce = torch.nn.functional.binary_cross_entropy_with_logits(
        base.decode(mean_hat), batch["x_next"], reduction="none").flatten(1).sum(-1)
    torch.testing.assert_close(terms["bce_next"], bce.mean())


def test_e2c_kl_target_stop_grad_keeps_the_kls_gradient_out_of_the_target():
    base, variant = pair(E2C, "kl_target_stop_grad")
    batch = _batch()
    loss, terms = seeded_loss(base, batch)
    loss_v, terms_v = seeded_loss(variant, batch)
    torch.testing.assert_close(loss_v, loss)               # the same value ...
    for model, lo in ((base, terms), (variant, terms_v)):
        model.zero_grad()
        lo["kl_transition"].backward()
    # ... but not the same gradient: the variant drops d KL / d q(z_{t+1}|x_{t+1}), the path
    # through the encoder's target output, and keeps the path through q(z_t|x_t)
    g_base = torch.cat([p.grad.flatten() for p in base.encoder.parameters()])
    g_var = torch.cat([p.grad.flatten() for p in variant.encoder.parameters()])
    assert not torch.allclose(g_base, g_var)


def test_rce_exact_bound_subtracts_the_log_determinant_of_m():
    base, exact = pair(RCE, "exact_bound")
    batch = _batch()
    loss, _ = seeded_loss(base, batch)
    loss_e, terms_e = seeded_loss(exact, batch)
    # the same draws by hand: z_hat, z_bar, u_bar, then w, r
    torch.manual_seed(0)
    (mu0, mu1), (logvar0, logvar1) = base.encode_pair(batch["x"], batch["x_next"])
    z_hat = mu1 + torch.exp(0.5 * logvar1) * torch.randn_like(mu1)
    mu_b, logvar_b = base.backward_encoder(batch["x"], z_hat)
    z_bar = mu_b + torch.exp(0.5 * logvar_b) * torch.randn_like(mu_b)
    u_bar = batch["u"] + base.u_perturb_std * torch.randn_like(batch["u"])
    w, r, _, _ = base.linearization(z_bar, u_bar)
    log_det = torch.log(1 + (w * r).sum(-1))               # log|det(I + w r^T)|, >= 0 as w, r >= 0
    assert (log_det >= 0).all()
    torch.testing.assert_close(terms_e["log_det_m"], log_det.mean())
    torch.testing.assert_close(loss_e, loss - log_det.mean())


@pytest.mark.parametrize("cls, variants", [(RCE, RCE_VARIANTS), (E2C, E2C_VARIANTS)])
def test_an_unknown_variant_names_the_valid_ones(cls, variants):
    with pytest.raises(ValueError, match="valid: " + ", ".join(variants)):
        cls(SHAPE, 2, 3, NET, TRANS, variant="bogus")
