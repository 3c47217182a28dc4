"""The generator and critic: the paper's shapes at width 1.0, scaling, heads, init, exported files."""

from __future__ import annotations

import pytest
import torch

from wganvo.config import ModelConfig
from wganvo.errors import DataError
from wganvo.models import Critic, Generator, images_to_input, load_gan, load_pose_model, save_gan, save_pose_model
from wganvo.models.export import load_model_state


def _convs(module: torch.nn.Module, cls: type) -> list[torch.nn.Module]:
    return [m for m in module.modules() if isinstance(m, cls)]


def test_critic_is_the_papers_network_at_width_one():
    critic = Critic(ModelConfig(width=1.0, dropout=0.5))
    convs = _convs(critic.trunk, torch.nn.Conv2d)
    assert [c.out_channels for c in convs] == [64, 128, 256, 512, 512]
    assert all(c.kernel_size == (5, 5) and c.stride == (2, 2) for c in convs)
    norms = _convs(critic.trunk, torch.nn.LayerNorm)
    assert len(norms) == 4  # every layer but the first
    assert [tuple(n.normalized_shape) for n in norms] == [(128, 24, 32), (256, 12, 16), (512, 6, 8), (512, 3, 4)]
    assert all(a.negative_slope == 0.2 for a in _convs(critic.trunk, torch.nn.LeakyReLU))
    assert critic.features == 512 * 3 * 4 == 6144
    assert critic.value_head.in_features == 6144 and critic.value_head.out_features == 1
    linears = _convs(critic.pose_head, torch.nn.Linear)
    assert [(m.in_features, m.out_features) for m in linears] == [(6144, 512), (512, 512), (512, 7)]
    assert [m.p for m in _convs(critic.pose_head, torch.nn.Dropout)] == [0.5, 0.5]


def test_generator_is_the_papers_network_at_width_one():
    gen = Generator(ModelConfig(width=1.0))
    assert gen.project.in_features == 128 and gen.project.out_features == 512 * 6 * 8
    deconvs = _convs(gen, torch.nn.ConvTranspose2d)
    assert [d.out_channels for d in deconvs] == [256, 128, 64, 2]
    assert all(d.kernel_size == (5, 5) and d.stride == (2, 2) for d in deconvs)
    assert len(_convs(gen, torch.nn.BatchNorm2d)) == 4  # after the projection and the first three deconvs


def test_forward_shapes_ranges_and_unit_quaternion():
    torch.manual_seed(0)
    cfg = ModelConfig(width=0.125)
    gen, critic = Generator(cfg), Critic(cfg)
    x = gen(torch.randn(5, cfg.z_dim))
    assert x.shape == (5, 2, 96, 128)
    assert x.min() >= -1 and x.max() <= 1
    value, t, q = critic(x)
    assert value.shape == (5, 1) and t.shape == (5, 3) and q.shape == (5, 4)
    torch.testing.assert_close(q.norm(dim=-1), torch.ones(5))
    v_only = critic(x, heads="value")
    assert v_only[1] is None and v_only[2] is None
    critic.eval()
    p_only = critic(x, heads="pose")
    assert p_only[0] is None
    torch.testing.assert_close(p_only[1], critic(x)[1])


def test_initial_rotation_is_near_identity_and_weights_have_std_002():
    torch.manual_seed(0)
    critic = Critic(ModelConfig(width=0.25)).eval()
    _, _, q = critic(torch.rand(4, 2, 96, 128) * 2 - 1)
    assert (q[:, 0] > 0.99).all()
    w = critic.pose_head[0].weight
    assert abs(float(w.detach().std()) - 0.02) < 0.002
    assert float(critic.trunk[0].bias.detach().abs().max()) == 0.0


def test_width_scales_channels_and_head():
    critic = Critic(ModelConfig(width=0.25))
    assert [c.out_channels for c in _convs(critic.trunk, torch.nn.Conv2d)] == [16, 32, 64, 128, 128]
    assert critic.features == 128 * 12
    assert critic.pose_head[0].out_features == 128
    assert [d.out_channels for d in _convs(Generator(ModelConfig(width=0.25)), torch.nn.ConvTranspose2d)] == [
        64,
        32,
        16,
        2,
    ]


def test_parameter_groups_split_the_heads():
    critic = Critic(ModelConfig(width=0.125))
    value = {id(p) for p in critic.value_parameters()}
    pose = {id(p) for p in critic.pose_parameters()}
    trunk = {id(p) for p in critic.trunk_parameters()}
    assert value & pose == trunk
    assert value | pose == {id(p) for p in critic.parameters()}


def test_images_to_input_maps_uint8_to_unit_range():
    x = images_to_input(torch.tensor([0, 255, 128], dtype=torch.uint8))
    torch.testing.assert_close(x, torch.tensor([-1.0, 1.0, 128 / 127.5 - 1]))
    with pytest.raises(TypeError):
        images_to_input(torch.zeros(3))


def test_pose_model_round_trip_loads_weights_only(tmp_path):
    torch.manual_seed(1)
    cfg = ModelConfig(width=0.125, dropout=0.3)
    critic = Critic(cfg).eval()
    path = tmp_path / "model.pt"
    save_pose_model(path, critic, cfg, {"fold": "03", "run": "wganvo_L_beta"})
    blob = torch.load(path, weights_only=True)  # plain data only
    assert blob["format"] == "wganvo-pose-model"
    loaded, meta = load_pose_model(path)
    assert meta == {"fold": "03", "run": "wganvo_L_beta"}
    assert loaded.cfg == cfg and not loaded.training
    x = torch.rand(2, 2, 96, 128) * 2 - 1
    for a, b in zip(critic(x), loaded(x), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_gan_round_trip(tmp_path):
    cfg = ModelConfig(width=0.125)
    critic, gen = Critic(cfg), Generator(cfg)
    save_gan(tmp_path / "gan.pt", critic, gen, cfg, {"fold": "07"})
    c2, g2, cfg2, meta = load_gan(tmp_path / "gan.pt")
    assert cfg2 == cfg and meta["fold"] == "07"
    for a, b in zip(gen.state_dict().values(), g2.state_dict().values(), strict=True):
        assert torch.equal(a, b)


def test_bad_model_files_are_one_line_errors(tmp_path):
    with pytest.raises(DataError, match="no such model file"):
        load_pose_model(tmp_path / "missing.pt")
    cfg = ModelConfig(width=0.125)
    save_gan(tmp_path / "gan.pt", Critic(cfg), Generator(cfg), cfg, {})
    with pytest.raises(DataError, match="expected a wganvo-pose-model file, found 'wganvo-gan'"):
        load_pose_model(tmp_path / "gan.pt")
    # Weights of one width with the config of another: which tensors do not fit, in one line.
    path = tmp_path / "model.pt"
    save_pose_model(path, Critic(cfg), cfg, {})
    blob = torch.load(path, weights_only=True)
    blob["model"]["width"] = 0.25
    torch.save(blob, path)
    shapes = r"different architecture \(shapes differ: pose_head.0.bias \(64,\) -> \(128,\)"
    with pytest.raises(DataError, match=shapes) as e:
        load_pose_model(path)
    assert "\n" not in str(e.value)
    (tmp_path / "junk.pt").write_bytes(b"not a torch file")
    with pytest.raises(DataError, match="not a model file of this project"):
        load_pose_model(tmp_path / "junk.pt")


def test_weights_of_another_architecture_are_one_line(tmp_path):
    small = Critic(ModelConfig(width=0.125)).state_dict()
    with pytest.raises(DataError, match=r"critic weights from a different architecture \(shapes differ") as e:
        load_model_state(tmp_path / "c.pt", "critic", Critic(ModelConfig(width=0.25)), small)
    assert "\n" not in str(e.value)
    small.pop("value_head.bias")
    with pytest.raises(DataError, match="missing: value_head.bias"):
        load_model_state(tmp_path / "c.pt", "critic", Critic(ModelConfig(width=0.125)), small)


def test_layer_norm_per_element_or_per_channel_as_the_authors():
    torch.manual_seed(0)
    element = Critic(ModelConfig(width=1.0))
    torch.manual_seed(0)
    channel = Critic(ModelConfig(width=1.0, layer_norm="channel"))
    count = lambda m: sum(p.numel() for p in m.parameters())  # noqa: E731
    assert round(count(element) / 1e6, 2) == 14.63
    assert round(count(channel) / 1e6, 2) == 14.28  # the authors' critic
    # Both normalise over (C, H, W) per sample; at initialisation (gain 1, bias 0) they agree.
    x = torch.randn(3, 2, 96, 128)
    a, b = element.trunk(x), channel.trunk(x)
    torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)
    norm = channel.trunk[3]
    assert tuple(norm.weight.shape) == (128,)
    with torch.no_grad():
        norm.weight[0] = 2.0  # a per-channel gain scales channel 0 only
    h = channel.trunk[:3](x)
    out = norm(h)
    ref = torch.nn.functional.layer_norm(h, h.shape[1:])
    torch.testing.assert_close(out[:, 0], 2 * ref[:, 0])
    torch.testing.assert_close(out[:, 1:], ref[:, 1:])
