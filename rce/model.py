"""RCE: Robust Locally-Linear Controllable Embedding (Banijamali et al., AISTATS 2018)."""
from __future__ import annotations

import torch
from torch import Tensor, nn

from rce.gaussian import (
    bce_with_logits_sum,
    bounded_logvar,
    entropy_diag,
    kl_diag,
    log_prob_diag,
    reparameterize,
)
from rce.latent import Batch, LatentModel, check_variant
from rce.linalg import rank_one_apply, rank_one_inverse
from rce.networks import (
    build_decoder,
    build_encoder,
    in_param_dtype,
    linear_params_size,
    mlp,
    scaled,
    split_linear_params,
)


class BackwardEncoder(nn.Module):
    """q_varphi(z_bar_t | x_t, z_hat_{t+1}) (Fig. 2b, appendix B's l1..l4).

    x_t -> l1 hidden; z_hat_{t+1} -> l2 hidden; concatenated -> l3 hidden -> l4 = 2 n_z
    (mean, log-variance).
    """

    def __init__(self, d_x: int, n_z: int, l1: int, l2: int, l3: int):
        super().__init__()
        self.n_z = n_z
        self.from_x = nn.Sequential(nn.Flatten(), nn.Linear(d_x, l1), nn.ReLU())
        self.from_z = nn.Sequential(nn.Linear(n_z, l2), nn.ReLU())
        self.head = mlp([l1 + l2, l3, 2 * n_z])

    def forward(self, x: Tensor, z_next: Tensor) -> tuple[Tensor, Tensor]:
        out = in_param_dtype(self.head(torch.cat([self.from_x(x), self.from_z(z_next)], dim=-1)), self)
        return out[:, : self.n_z], bounded_logvar(out[:, self.n_z :])


class LinearizationNet(nn.Module):
    """(z_bar, u_bar) -> l5 -> l6 -> l7 = (w, r, B_t, c_t), with M_t = I + w r^T = A_t^-1 (Eq. 11).

    w, r >= 0 through a softplus (the paper's "non-negative activation"), so 1 + r^T w >= 1 and
    M_t is always invertible.
    """

    def __init__(self, n_z: int, n_u: int, l5: int, l6: int):
        super().__init__()
        self.n_z, self.n_u = n_z, n_u
        self.net = mlp([n_z + n_u, l5, l6, linear_params_size(n_z, n_u)])

    def forward(self, z: Tensor, u: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        out = in_param_dtype(self.net(torch.cat([z, u], -1)), self)   # softplus in fp32 under bf16
        w, r, B, c = split_linear_params(out, self.n_z, self.n_u)
        return nn.functional.softplus(w), nn.functional.softplus(r), B, c


# Named variants (model.params.variant); "bound" is the paper's L^RCE, the default.
VARIANTS = {
    "bound": "the paper's L^RCE (Eq. 13)",
    "exact_bound": "the exact ELBO: L^RCE + E log(1 + r^T w), the Jacobian term the appendix drops "
                   "when it cancels the two Dirac deltas (|det M_t| = 1 + r^T w)",
}


class RCE(LatentModel):
    """The RCE model: encoder q_phi, decoder p(x|z), backward encoder q_varphi, linearization net.

    Loss (the negative of Eq. 13, per sample, averaged over the batch):
        BCE(x_{t+1} | dec(z_hat_{t+1}))
      + beta * KL(q_varphi(z_bar_t | x_t, z_hat_{t+1}) || q_phi(z_bar_t | x_t))
      - beta * H(q_phi(z_hat_{t+1} | x_{t+1}))
      - log N(z_t; mu_phi(x_t), Sigma_phi(x_t)),
    with z_hat_{t+1} ~ q_phi(.|x_{t+1}), z_bar_t ~ q_varphi, u_bar_t = u_t + N(0, s^2) and the
    deterministic reverse transition z_t = M_t (z_hat_{t+1} - B_t u_t - c_t). beta is the weight
    of the two middle terms (the paper anneals it from 10 to 1 on the pendulum).
    """

    def __init__(self, obs_shape, n_u: int, n_z: int, net, transition, width_scale: float = 1.0,
                 u_perturb_std: float = 0.0, middle_weight_start: float = 1.0,
                 middle_weight_end: float = 1.0, middle_weight_epochs: int = 0,
                 variant: str = "bound"):
        super().__init__()
        self.n_z, self.n_u = n_z, n_u
        d_x = int(torch.tensor(obs_shape).prod())
        s = width_scale
        self.encoder = build_encoder(net, obs_shape, n_z, s)
        self.decoder = build_decoder(net, obs_shape, n_z, s)
        self.backward_encoder = BackwardEncoder(
            d_x, n_z, scaled(transition.l1, s), scaled(transition.l2, s), scaled(transition.l3, s))
        self.linearization = LinearizationNet(n_z, n_u, scaled(transition.l5, s), scaled(transition.l6, s))
        self.u_perturb_std = float(u_perturb_std)
        self.schedule = (float(middle_weight_start), float(middle_weight_end), int(middle_weight_epochs))
        self.middle_weight = float(middle_weight_start)
        self.variant = check_variant(variant, VARIANTS, "rce")

    def begin_epoch(self, epoch: int, n_epochs: int) -> None:
        start, end, span = self.schedule
        frac = 1.0 if span <= 0 else min(1.0, epoch / span)
        self.middle_weight = start + (end - start) * frac

    def pair_loss(self, batch: Batch) -> tuple[Tensor, dict[str, Tensor]]:
        x, u, x_next = batch["x"], batch["u"], batch["x_next"]
        (mu0, mu1), (logvar0, logvar1) = self.encode_pair(x, x_next)
        # mu0, logvar0: p(z_t|x_t) = q_phi(.|x_t); mu1, logvar1: q_phi(z_hat_{t+1}|x_{t+1})  [B, n_z]
        z_hat = reparameterize(mu1, logvar1)
        mu_b, logvar_b = self.forward_net(self.backward_encoder, x, z_hat)   # q_varphi(z_bar_t|x_t, z_hat)
        z_bar = reparameterize(mu_b, logvar_b)
        u_bar = u + self.u_perturb_std * torch.randn_like(u)
        w, r, B, c = self.forward_net(self.linearization, z_bar, u_bar)
        v = z_hat - (B @ u[..., None]).squeeze(-1) - c       # [B, n_z]
        z_t = rank_one_apply(w, r, v)                        # M_t v, M_t = I + w r^T

        recon = bce_with_logits_sum(self.decode(z_hat), x_next)
        kl = kl_diag(mu_b, logvar_b, mu0, logvar0)
        entropy = entropy_diag(logvar1)
        nll_z = -log_prob_diag(z_t, mu0, logvar0)
        beta = self.middle_weight
        total = recon + beta * (kl - entropy) + nll_z
        terms = {"bce_next": recon.mean(), "kl_backward": kl.mean(),
                 "entropy_next": entropy.mean(), "nll_z": nll_z.mean()}
        if self.variant == "exact_bound":   # -(L^RCE + log|det M_t|), log|det M_t| = log(1 + r^T w)
            log_det = torch.log1p((r * w).sum(-1))
            total = total - log_det
            terms["log_det_m"] = log_det.mean()
        return total.mean(), terms

    def linearize(self, z: Tensor, u: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """A_t = M_t^-1 (Sherman-Morrison), B_t, c_t at the linearization point (z, u)."""
        w, r, B, c = self.forward_net(self.linearization, z, u)
        return rank_one_inverse(w, r), B, c
