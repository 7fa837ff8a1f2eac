"""The paper's networks as torch modules, shared by the autoencoder, PPO, export and bench.

    Encoder      61 -> 128 -> 64 -> 32 -> N        ReLU hidden, linear output
    Decoder      N -> 32 -> 64 -> 128 -> 61        ReLU hidden, linear output
    Autoencoder  decoder(encoder(x)), on standardised x (train/ae.py standardises; the checkpoint
                 carries mean/std and the exported C encoder/decoder take/return raw units)
    Policy       N+8 -> 128 -> 128 -> 4            ReLU hidden, tanh output times a per-output scale,
                 with its input normalisation (in_mean, in_std) as buffers; N+9 inputs in a layout
                 with the yaw-rate command (train/env.py LAYOUTS, which also has the encoder reading
                 the mirrored state)

Encoder/Decoder are nn.Sequential (state_dict keys "0.weight", "2.weight", ...), the layout
train/ae.py's checkpoints use. The C side (libgait/include/gait/mlp.h) computes, per network,
    y = out_bias + out_scale * act_out(MLP((u - in_mean) / in_std))
and `Normalised` below is that same function in torch (export's reference for the C test vectors).

Checkpoints that `python -m train export` reads:
  autoencoder: {"kind": "autoencoder", "latent": N, "encoder": sd, "decoder": sd (or "state_dict" of
                Autoencoder), "mean": (61,), "std": (61,), "meta": {...}}   (train/ae.py writes it)
  policy:      {"kind": "policy", "latent": N, "layout": a train/env.py LAYOUTS name, "state_dict":
               Policy.state_dict(), "meta": {...}} (save_policy_checkpoint writes it; no "layout": the paper's)
meta keys export reads when present: what, command, git, data, data_sha256, epochs_done, epochs,
iterations_done, wall_s, device, loss_train, loss_heldout, final_loss, trained (bool), and for a policy
encoder_sha256: the sha256 (weights/encoder_nN.h's GAIT_W_..._SHA256) of the encoder whose z it was
trained on, so the controller can refuse a policy paired with another encoder.
"""
import torch
from torch import nn

from train.env import obs_dim

NX = 61
AE_HIDDEN = (128, 64, 32)
POLICY_HIDDEN = (128, 128)
POLICY_EXTRA = 8  # e_vbar (2), v_d (2), a_prev (4)
ACTION_DIM = 4
LATENTS = (2, 4, 8)
# Default bound of each action (tanh output scale), in the policy's frame (gait/latent.h): swing-foot
# landing point relative to the stance foot, x forward and y towards the swing side (m; ALIP's steps
# reach about 0.55 m in x at 1.4 m/s and 0.55 m in y when starting), base-velocity offsets x, y (m/s).
# Must equal gait_env_config.action_bound (the environment clips to it); a buffer, exported.
POLICY_SCALE = (0.8, 0.8, 0.5, 0.5)


def dims(kind, n, layout="paper"):
    if kind == "encoder":
        return [NX, *AE_HIDDEN, n]
    if kind == "decoder":
        return [n, *AE_HIDDEN[::-1], NX]
    if kind == "policy":
        return [obs_dim(n, layout), *POLICY_HIDDEN, ACTION_DIM]
    raise ValueError(f"unknown network kind {kind!r}")


def _layers(sizes):
    out = []
    for i in range(len(sizes) - 1):
        out.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            out.append(nn.ReLU())
    return out


class Encoder(nn.Sequential):
    def __init__(self, n):
        super().__init__(*_layers(dims("encoder", n)))
        self.latent = n


class Decoder(nn.Sequential):
    def __init__(self, n):
        super().__init__(*_layers(dims("decoder", n)))
        self.latent = n


class Autoencoder(nn.Module):
    def __init__(self, n):
        super().__init__()
        self.latent = n
        self.encoder = Encoder(n)
        self.decoder = Decoder(n)

    def encode(self, x):
        return self.encoder(x)

    def decode(self, z):
        return self.decoder(z)

    def forward(self, x):
        return self.decoder(self.encoder(x))


class Policy(nn.Module):
    """a = scale * tanh(net((s - in_mean) / in_std)); PPO's fixed-covariance Gaussian uses a as its mean."""

    def __init__(self, n, scale=POLICY_SCALE, layout="paper"):
        super().__init__()
        self.latent, self.layout = n, layout
        d = dims("policy", n, layout)
        self.net = nn.Sequential(*_layers(d))
        self.register_buffer("in_mean", torch.zeros(d[0]))
        self.register_buffer("in_std", torch.ones(d[0]))
        self.register_buffer("scale", torch.tensor(scale, dtype=torch.float32))

    def forward(self, s, clip=None):
        """clip: PPO's training clips the normalised input to +-clip, and so does the C inference
        (libgait/src/mlp.c) with the clip its header records (IN_CLIP); None: no clip."""
        x = (s - self.in_mean) / self.in_std
        if clip:
            x = x.clamp(-clip, clip)
        return self.scale * torch.tanh(self.net(x))


# The turning layout's yaw-rate input is normalised by this fixed spread (rad/s): about the standard
# deviation of a uniform draw over +-0.5 rad/s, so the input is of order one.
TURN_WZ_STD = 0.3


def widen(policy, layout):
    """A Policy of `layout` with the weights of `policy` (the paper's layout or the mirror one): its first
    layer's weights, with a zero column for each appended input, whose normalisation is mean 0 and std
    TURN_WZ_STD. In the policy's own mirror setting it computes exactly what `policy` does, so a fine-tune
    starts at it for every command; from the paper's layout into a mirror one the encoder reads the
    mirrored state in right stance, so it steps in either stance as `policy` does in left stance."""
    if policy.layout not in ("paper", "mirror"):
        raise ValueError(f"widen: the policy is of the {policy.layout!r} layout, not one without the yaw rate")
    out = Policy(policy.latent, scale=tuple(float(x) for x in policy.scale), layout=layout)
    k = obs_dim(policy.latent, "paper")
    with torch.no_grad():
        for src, dst in zip(linears(policy.net), linears(out.net)):
            if dst.weight.shape[1] == src.weight.shape[1]:
                dst.weight.copy_(src.weight)
            else:
                dst.weight.zero_()
                dst.weight[:, :k] = src.weight
            dst.bias.copy_(src.bias)
        out.in_mean.zero_()
        out.in_std.fill_(TURN_WZ_STD)
        out.in_mean[:k] = policy.in_mean
        out.in_std[:k] = policy.in_std
    return out


def linears(seq):
    """The nn.Linear layers of a Sequential, in order."""
    return [m for m in seq if isinstance(m, nn.Linear)]


class Normalised(nn.Module):
    """What the C code computes: y = out_bias + out_scale * act(mlp(clip((u - in_mean) / in_std))), the clip
    to +-in_clip as Policy.forward's (0: none)."""

    def __init__(self, mlp, in_mean, in_std, out_scale, out_bias, out_act, in_clip=0.0):
        super().__init__()
        self.mlp = mlp
        self.out_act = out_act
        self.in_clip = float(in_clip)
        for k, v in (("in_mean", in_mean), ("in_std", in_std), ("out_scale", out_scale), ("out_bias", out_bias)):
            self.register_buffer(k, torch.as_tensor(v, dtype=torch.float32).clone())

    def forward(self, u):
        x = (u - self.in_mean) / self.in_std
        if self.in_clip:
            x = x.clamp(-self.in_clip, self.in_clip)
        h = self.mlp(x)
        if self.out_act == "tanh":
            h = torch.tanh(h)
        return self.out_bias + self.out_scale * h


def save_policy_checkpoint(path, policy, meta):
    """The policy checkpoint `python -m train export` reads (meta: see the module docstring)."""
    import os
    tmp = str(path) + ".tmp"
    ck = {"kind": "policy", "latent": int(policy.latent), "state_dict": policy.state_dict(), "meta": dict(meta)}
    if getattr(policy, "layout", "paper") != "paper":  # the paper's checkpoints stay as they were
        ck["layout"] = policy.layout
    torch.save(ck, tmp)
    os.replace(tmp, path)
