"""E2C: Embed to Control (Watter et al., NIPS 2015), the paper's baseline (its section 2.3)."""
from __future__ import annotations

import torch
from torch import Tensor, nn

from rce.gaussian import (
    bce_with_logits_sum,
    kl_diag_std_normal,
    kl_rank_one_to_diag,
    kl_rank_one_to_diag_public,
    reparameterize,
)
from rce.latent import Batch, LatentModel, check_variant
from rce.linalg import rank_one_logabsdet, rank_one_matrix
from rce.networks import build_decoder, build_encoder, linear_params_size, mlp, scaled, split_linear_params


class E2CTransition(nn.Module):
    """h(z_bar) -> (v, r, B, o) with A = I + v r^T; same hidden sizes as RCE's linearization net."""

    def __init__(self, n_z: int, n_u: int, l5: int, l6: int):
        super().__init__()
        self.n_z, self.n_u = n_z, n_u
        self.net = mlp([n_z, l5, l6, linear_params_size(n_z, n_u)])

    def forward(self, z: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        return split_linear_params(self.net(z), self.n_z, self.n_u)


# Named variants (model.params.variant), each one hypothesis for the paper's E2C numbers (its
# noise claim); "exact" is E2C as the SPEC defines it, the default.
VARIANTS = {
    "exact": "the SPEC's E2C: exact full-covariance transition KL, a sample decoded",
    "public_kl": "the transition KL as public E2C ports print it: the variance ratio counted "
                 "twice in its log-determinant (rce.gaussian.kl_rank_one_to_diag_public)",
    "decode_mean": "the next frame decoded from the transition's mean A mu_t + B u_t + o_t "
                   "instead of its sample",
    "kl_target_stop_grad": "no gradient of the transition KL into the encoder's q(z_{t+1}|x_{t+1}) "
                           "(its target is held fixed)",
}


class E2C(LatentModel):
    """E2C with a full-covariance transition and a lambda-weighted consistency KL.

    Loss per sample (averaged over the batch):
        BCE(x_t | dec(z_t)) + BCE(x_{t+1} | dec(z_hat_{t+1})) + KL(q(z_t|x_t) || N(0, I))
      + lambda * KL(N(A mu_t + B u_t + o_t, A Sigma_t A^T) || q(z_{t+1}|x_{t+1})),
    with z_t ~ q(z|x_t) (a sample is decoded, not the mean), A, B, o = h(z_t), and
    z_hat_{t+1} = A z_t + B u_t + o_t, a sample of the transition distribution.
    """

    def __init__(self, obs_shape, n_u: int, n_z: int, net, transition, width_scale: float = 1.0,
                 kl_lambda: float = 0.25, variant: str = "exact"):
        super().__init__()
        self.n_z, self.n_u = n_z, n_u
        s = width_scale
        self.encoder = build_encoder(net, obs_shape, n_z, s)
        self.decoder = build_decoder(net, obs_shape, n_z, s)
        self.transition = E2CTransition(n_z, n_u, scaled(transition.l5, s), scaled(transition.l6, s))
        self.kl_lambda = float(kl_lambda)
        self.variant = check_variant(variant, VARIANTS, "e2c")

    def pair_loss(self, batch: Batch) -> tuple[Tensor, dict[str, Tensor]]:
        x, u, x_next = batch["x"], batch["u"], batch["x_next"]
        (mu0, mu1), (logvar0, logvar1) = self.encode_pair(x, x_next)
        z0 = reparameterize(mu0, logvar0)                               # [B, n_z]
        v, r, B, o = self.forward_net(self.transition, z0)
        A = rank_one_matrix(v, r)                                       # [B, n_z, n_z]
        Bu_o = (B @ u[..., None]).squeeze(-1) + o
        z_hat = (A @ z0[..., None]).squeeze(-1) + Bu_o                  # sample of N(A mu + Bu + o, C)
        mean_hat = (A @ mu0[..., None]).squeeze(-1) + Bu_o

        decoded_next = mean_hat if self.variant == "decode_mean" else z_hat
        logits_now, logits_next = self.decode(torch.cat([z0, decoded_next])).chunk(2)  # 2B rows
        bce_now = bce_with_logits_sum(logits_now, x)
        bce_next = bce_with_logits_sum(logits_next, x_next)
        kl_prior = kl_diag_std_normal(mu0, logvar0)
        kl = kl_rank_one_to_diag_public if self.variant == "public_kl" else kl_rank_one_to_diag
        if self.variant == "kl_target_stop_grad":
            mu1, logvar1 = mu1.detach(), logvar1.detach()
        kl_trans = kl(mean_hat, A, logvar0, rank_one_logabsdet(v, r), mu1, logvar1)
        total = bce_now + bce_next + kl_prior + self.kl_lambda * kl_trans
        terms = {"bce_now": bce_now.mean(), "bce_next": bce_next.mean(),
                 "kl_prior": kl_prior.mean(), "kl_transition": kl_trans.mean()}
        return total.mean(), terms

    def linearize(self, z: Tensor, u: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """A(z), B(z), o(z) evaluated at z (E2C's transition does not depend on u)."""
        v, r, B, o = self.forward_net(self.transition, z)
        return rank_one_matrix(v, r), B, o
