"""Encoder/decoder builders: every env config's nets map its images to 2 n_z and back to the
image shape, at full size (the appendix's layer sizes) and at the smoke profile's width_scale."""
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from bench.config import NetConfig
from rce.networks import build_decoder, build_encoder

CONF = Path(__file__).resolve().parent.parent / "conf" / "env"
OBS_SHAPES = {"planar": (1, 40, 40), "pendulum": (2, 48, 48), "cartpole": (2, 80, 80),
              "arm": (2, 128, 128)}


def _env(name):
    cfg = OmegaConf.load(CONF / f"{name}.yaml")
    net = OmegaConf.merge(OmegaConf.structured(NetConfig), cfg.net)  # the schema's defaults
    return net, int(cfg.n_z)


@pytest.mark.parametrize("name", sorted(OBS_SHAPES))
@pytest.mark.parametrize("width_scale", [1.0, 0.1])
def test_encoder_decoder_shapes_round_trip(name, width_scale):
    net, n_z = _env(name)
    shape = OBS_SHAPES[name]
    torch.manual_seed(0)
    encoder = build_encoder(net, shape, n_z, width_scale)
    decoder = build_decoder(net, shape, n_z, width_scale)
    x = torch.rand(2, *shape)
    with torch.no_grad():
        mean, logvar = encoder(x)
        logits = decoder(mean)
    assert mean.shape == logvar.shape == (2, n_z)
    assert logits.shape == (2, *shape)
    assert torch.isfinite(logits).all()


def test_conv_nets_are_the_appendix_layers():
    """Cartpole at full width: conv 32 s1, 32 s2, 32 s2, 10 s2 (80 -> 10 px) - 200 - 16, and
    200 - 1000 (= 10 x 10 x 10) - conv 32, up, conv 32, up, conv 32, up - conv 2."""
    net, n_z = _env("cartpole")
    enc = build_encoder(net, (2, 80, 80), n_z).body
    convs = [m for m in enc if isinstance(m, torch.nn.Conv2d)]
    assert [(c.out_channels, c.kernel_size, c.stride) for c in convs] == [
        (32, (5, 5), (1, 1)), (32, (5, 5), (2, 2)), (32, (5, 5), (2, 2)), (10, (5, 5), (2, 2))]
    dense = [m for m in enc.modules() if isinstance(m, torch.nn.Linear)]
    assert [(d.in_features, d.out_features) for d in dense] == [(1000, 200), (200, 16)]
    dec = build_decoder(net, (2, 80, 80), n_z).body
    dense = [m for m in dec.modules() if isinstance(m, torch.nn.Linear)]
    assert [(d.in_features, d.out_features) for d in dense] == [(8, 200), (200, 1000)]
    convs = [m for m in dec if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [32, 32, 32, 2]
    assert sum(isinstance(m, torch.nn.Upsample) for m in dec) == 3
    arm_net, _ = _env("arm")
    arm_dense = [m for m in build_decoder(arm_net, (2, 128, 128), 8).body.modules()
                 if isinstance(m, torch.nn.Linear)]
    assert arm_dense[-1].out_features == 2560  # 10 x 16 x 16


def test_conv_decoder_rejects_an_image_side_it_cannot_reach():
    net, n_z = _env("cartpole")
    with pytest.raises(ValueError, match="not divisible"):
        build_decoder(net, (2, 84, 84), n_z)


def test_unknown_kind_lists_the_valid_ones():
    net = OmegaConf.structured(NetConfig(kind="resnet"))
    with pytest.raises(ValueError, match="valid: mlp, conv"):
        build_encoder(net, (1, 8, 8), 2)
