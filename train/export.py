"""python -m train export: torch checkpoints -> C weight headers in weights/, plus test vectors.

    python -m train export --all [--ae N=CKPT ...] [--policy N=CKPT ...] [--runs train/runs] [--out weights]
    python -m train export CKPT [CKPT ...]          (just the networks in these checkpoints)

--all writes every network libgait registers (encoder, decoder, policy for N = 2, 4, 8, and any variant
of another input layout, policy_nN_<layout>.h, in --out, written again from itself). For each of the paper's it
takes the checkpoint given, else the one found in --runs (ae_nN/model.pt for the autoencoder,
ppo_nN/model.pt for the policy), else a seeded random initialisation marked untrained -- except that
a header already marked trained is kept (checkpoints are not committed, so a fresh clone must not
turn trained weights back into noise; --replace-trained overrides). `make weights` runs exactly
this, so "retrain, then `make weights`" regenerates the headers.

    python -m train export HEADER [...]            (a header again, from its own contents: the same
                                                     numbers, with the metadata fields this export writes)

A policy of another input layout than the paper's (train/env.py LAYOUTS; its checkpoint's "layout") is
weights/policy_n<N>_<layout>.h (policy_n2_turn.h, policy_n2_mirror.h), whose <P>_LAYOUT names
GAIT_POLICY_LAYOUT_<LAYOUT>; the paper's headers name no layout (libgait reads them as the paper's).

Each network gives weights/<kind>_n<N>.h (dimensions, activations, normalisation, the clip of the
normalised inputs, output scale, the tensors, a sha256 of the tensors, metadata strings and, for a policy,
the command envelope it was trained on) and weights/vectors/<kind>_n<N>.h (inputs and torch's outputs
for them, computed in float64 and rounded to float32, which tests/c/test_mlp.c checks the C inference
against; a second set of inputs lies past the input clip). A trained header that --all keeps (no
checkpoint) is written again from its own contents, so its numbers stay byte for byte and only the
metadata fields are brought up to date.

The input clip (IN_CLIP) is the one the network was trained with: a policy's normalised inputs are
clamped to +-C in PPO (train/ppo --obs-clip; recorded as meta "obs_clip", or in the data string as
"normalised inputs clipped to +-C in training"); 0 (no clip) for the autoencoder and imitation.

The command envelope (CMD_*: v_x, v_y, base height; gait_cmd_envelope) is the ranges the training
environment drew commands from: meta "command_envelope" ({"vx": [lo, hi], "vy": ..., "height": ...})
when the run recorded it. A checkpoint or header without it gets the envelope inferred from its
metadata, and its CMD_SOURCE says so: v_x and v_y from LEGACY_DRAW (the environment's draw ranges,
which no option of train/ppo or train/imitate set), the height from DEFAULT_HEIGHT and every
"commanded base heights U[lo, hi] m" phase its data string records. The output depends
only on the checkpoint: the same checkpoint gives byte-identical files (no dates, no absolute paths of
the checkpoint, fixed number formatting, test inputs seeded from the weights' hash).
"""
import copy
import hashlib
import os
import re
import sys

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KINDS = ("encoder", "decoder", "policy")
N_VECTORS = 16
N_CLIP_VECTORS = 4
# the clip the past-the-clip test vectors are computed with when the network itself has none (the
# C test applies it to a copy of the network): train/ppo's default --obs-clip
TEST_CLIP = 10.0
# the command axes of a policy's envelope, in gait_cmd_axis order (gait/mlp.h), with their units
CMD_AXES = (("vx", "m/s"), ("vy", "m/s"), ("height", "m"))
# gait_env_config_default's command draw ranges (libgait/env/env.c) at every commit that trained a
# policy without a recorded envelope: no option of train/ppo or train/imitate changed them
LEGACY_DRAW = {"vx": (-0.75, 1.4), "vy": (-0.2, 0.2)}
# gait_config.height: the base height of a training command that sets none
DEFAULT_HEIGHT = 1.0
# what a policy header says of an input layout other than the paper's (train/env.py LAYOUTS)
LAYOUT_TEXT = {
    "turn": "the paper's N + 8, then the yaw-rate command in the policy's frame",
    "mirror": "the paper's N + 8, the encoder reading the state mirrored in right stance (gait_features_mirror)",
    "turn_mirror": "the paper's N + 8, then the yaw-rate command in the policy's frame, the encoder reading the "
                   "state mirrored in right stance (gait_features_mirror)",
}


# ---------------------------------------------------------------------------------------------
# a network to write: tensors in the C layout plus metadata strings
class Spec:
    def __init__(self, kind, n, mlp, in_mean, in_std, out_scale, out_bias, meta, trained, source, encoder_sha256="",
                 in_clip=0.0, envelope=None, layout="paper"):
        import torch
        from train import nets
        self.kind, self.n, self.layout = kind, int(n), layout
        self.dims = nets.dims(kind, self.n, layout)
        self.mlp = mlp.eval()
        lin = nets.linears(mlp)
        if [lin[0].in_features] + [m.out_features for m in lin] != self.dims:
            raise ValueError(f"{kind} N={n}: layer sizes {[lin[0].in_features] + [m.out_features for m in lin]}"
                             f" are not the architecture's {self.dims}")
        f32 = lambda t: np.ascontiguousarray(torch.as_tensor(t).detach().cpu().numpy(), dtype="<f4")
        # input-major (W^T) so the C kernel vectorises over outputs
        self.w = [np.ascontiguousarray(f32(m.weight).T) for m in lin]
        self.b = [f32(m.bias) for m in lin]
        self.in_mean, self.in_std = f32(in_mean).reshape(-1), f32(in_std).reshape(-1)
        self.out_scale, self.out_bias = f32(out_scale).reshape(-1), f32(out_bias).reshape(-1)
        if self.in_mean.size != self.dims[0] or self.in_std.size != self.dims[0]:
            raise ValueError(f"{kind} N={n}: normalisation has the wrong size")
        if self.out_scale.size != self.dims[-1] or self.out_bias.size != self.dims[-1]:
            raise ValueError(f"{kind} N={n}: output scale/bias has the wrong size")
        for name, a in self.tensors():
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{kind} N={n}: {name} holds non-finite values")
        if np.any(self.in_std <= 0):
            raise ValueError(f"{kind} N={n}: in_std must be > 0")
        self.out_act = "tanh" if kind == "policy" else "linear"
        self.meta = meta
        self.trained = bool(trained)
        self.source = source
        # the encoder this network goes with (policy: trained on its z; decoder: same autoencoder)
        self.encoder_sha256 = encoder_sha256 or ""
        # the clip of the normalised inputs the network was trained with (0: none)
        self.in_clip = float(np.float32(in_clip))
        if not (np.isfinite(self.in_clip) and self.in_clip >= 0):
            raise ValueError(f"{kind} N={n}: input clip {in_clip} must be >= 0")
        # (ranges {axis: (lo, hi)}, how they were determined) for a policy, None otherwise
        self.envelope = envelope
        self.sha256 = hashlib.sha256(b"".join(a.tobytes() for _, a in self.tensors())).hexdigest()

    @property
    def name(self):
        return f"{self.kind}_n{self.n}" + ("" if self.layout == "paper" else f"_{self.layout}")

    def tensors(self):
        out = []
        for l, (w, b) in enumerate(zip(self.w, self.b)):
            out += [(f"w{l}", w), (f"b{l}", b)]
        return out + [("in_mean", self.in_mean), ("in_std", self.in_std),
                      ("out_scale", self.out_scale), ("out_bias", self.out_bias)]

    def reference(self):
        from train import nets
        return nets.Normalised(self.mlp, self.in_mean, self.in_std, self.out_scale, self.out_bias, self.out_act,
                               in_clip=self.in_clip)


# ---------------------------------------------------------------------------------------------
# checkpoints
def _source(path):
    p = os.path.abspath(path)
    rel = os.path.relpath(p, REPO)
    name = rel if not rel.startswith("..") else os.path.basename(p)
    with open(p, "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()
    return f"{name} (sha256 {digest[:16]})"


def _g(v):
    return f"{v:.6g}" if isinstance(v, float) else str(v)


_ABS_PATH = re.compile(r"(?<![\w.~])/(?:[\w.+-]+/)*[\w.+-]+")


def shown_paths(text):
    """text with every absolute path as a user of a fresh clone would type it: relative to the repository,
    or its bare name when it lies outside (a header records no path of the machine that made it)."""
    def one(mo):
        r = os.path.relpath(mo.group(0), REPO)
        return os.path.basename(mo.group(0)) if r.startswith("..") else r
    return _ABS_PATH.sub(one, text)


def _meta_strings(meta, default_what):
    m = meta or {}
    producer = "; ".join(_g(m[k]) if k != "git" else f"git {m[k]}" for k in ("what", "command", "git") if k in m)
    data = "; ".join(x for x in (str(m["data"]) if "data" in m else "",
                                 f"sha256 {m['data_sha256']}" if "data_sha256" in m else "",
                                 f"{m['samples_train']} training samples" if "samples_train" in m else "") if x)
    parts = []
    if "epochs_done" in m:
        parts.append(f"{m['epochs_done']}" + (f"/{m['epochs']}" if "epochs" in m else "") + " epochs")
    if "iterations_done" in m:
        parts.append(f"{m['iterations_done']} iterations")
    if "rounds_done" in m:
        parts.append(f"{m['rounds_done']} DAgger rounds")
    if "batch" in m:
        parts.append(f"batch {m['batch']}")
    if "lr" in m:
        parts.append(f"lr {_g(m['lr'])}")
    if "wall_s" in m:
        parts.append(f"{_g(float(m['wall_s']))} s wall")
    if "device" in m:
        parts.append(f"on {m['device']}")
    if "final_loss" in m:
        loss = _g(m["final_loss"])
    elif "loss_train" in m:
        loss = f"MSE train {_g(float(m['loss_train']))}" + (
            f", held-out {_g(float(m['loss_heldout']))}" if "loss_heldout" in m else "") + " (standardised)"
    else:
        loss = "n/a"
    if "trained" in m:
        trained = bool(m["trained"])
    else:
        trained = int(m.get("epochs_done", 0) or 0) > 0 or int(m.get("iterations_done", 0) or 0) > 0
    producer, data = shown_paths(producer), shown_paths(data)
    return dict(producer=producer or default_what, data=data or "unknown", training=", ".join(parts) or "unknown",
                final_loss=loss), trained


def _encoder_sha(meta):
    """sha256 of the encoder a policy was trained with: meta["encoder_sha256"], else the first
    "encoder sha256 <64 hex>" in meta["data"] (train/ppo.py's wording), else unknown ("")."""
    import re
    if meta.get("encoder_sha256"):
        return str(meta["encoder_sha256"])
    m = re.search(r"encoder sha256 ([0-9a-f]{64})", str(meta.get("data", "")))
    return m.group(1) if m else ""


_CLIP_TEXT = re.compile(r"normalised inputs clipped to \+-([0-9.eE+-]+) in training")
_HEIGHTS_TEXT = re.compile(r"commanded base heights U\[([0-9.]+), ([0-9.]+)\] m")


def input_clip(meta):
    """The clip of the normalised inputs a policy was trained with: meta["obs_clip"], else the one its
    data string records (train/ppo's wording), else 0 (none)."""
    if meta.get("obs_clip") is not None:
        return float(meta["obs_clip"])
    m = _CLIP_TEXT.findall(str(meta.get("data", "")))
    return float(m[-1]) if m else 0.0


def command_envelope(meta):
    """({axis: (lo, hi)}, how it was determined) for a policy's metadata (see the module doc)."""
    rec = meta.get("command_envelope")
    if rec:
        env = {a: (float(rec[a][0]), float(rec[a][1])) for a, _ in CMD_AXES}
        return env, "recorded by the training run"
    lo = hi = DEFAULT_HEIGHT
    phases = _HEIGHTS_TEXT.findall(str(meta.get("data", "")))
    for a, b in phases:
        lo, hi = min(lo, float(a)), max(hi, float(b))
    env = {"vx": LEGACY_DRAW["vx"], "vy": LEGACY_DRAW["vy"], "height": (lo, hi)}
    return env, ("inferred from the metadata, which records no envelope: v_x and v_y are the training environment's "
                 "draw ranges, which no option of train/ppo or train/imitate changed; the height is the default "
                 f"{DEFAULT_HEIGHT:g} m" + "".join(f" and U[{a}, {b}] m" for a, b in phases)
                 + (" (its commanded base heights)" if phases else ", the only one it was commanded"))


def from_checkpoint(path):
    import torch
    from train import nets
    ck = torch.load(path, map_location="cpu", weights_only=False)
    if not isinstance(ck, dict) or "kind" not in ck:
        raise ValueError(f"{path}: not a train/ checkpoint (no 'kind')")
    n = int(ck.get("latent", ck.get("latent_n", 0)))
    if n not in nets.LATENTS:
        raise ValueError(f"{path}: latent size {n} is not one of {nets.LATENTS}")
    src = _source(path)
    if ck["kind"] == "autoencoder":
        ae = nets.Autoencoder(n)
        if "encoder" in ck and "decoder" in ck:
            ae.encoder.load_state_dict(ck["encoder"])
            ae.decoder.load_state_dict(ck["decoder"])
        else:
            ae.load_state_dict(ck["state_dict"])
        mean = np.asarray(ck["mean"], dtype=np.float32)
        std = np.asarray(ck["std"], dtype=np.float32)
        meta, trained = _meta_strings(ck.get("meta"), "autoencoder checkpoint")
        one, zero = np.ones(n, np.float32), np.zeros(n, np.float32)
        enc = Spec("encoder", n, ae.encoder, mean, std, one, zero, meta, trained, src)
        return [enc, Spec("decoder", n, ae.decoder, zero, one, std, mean, meta, trained, src, enc.sha256)]
    if ck["kind"] == "policy":
        layout = ck.get("layout", "paper")
        pol = nets.Policy(n, layout=layout)
        pol.load_state_dict(ck["state_dict"])
        raw = ck.get("meta") or {}
        meta, trained = _meta_strings(raw, "policy checkpoint")
        return [Spec("policy", n, pol.net, pol.in_mean, pol.in_std, pol.scale, np.zeros(4, np.float32),
                     meta, trained, src, _encoder_sha(raw), in_clip=input_clip(raw), envelope=command_envelope(raw),
                     layout=layout)]
    raise ValueError(f"{path}: unknown checkpoint kind {ck['kind']!r}")


def from_header(path):
    """The Spec of a header this module wrote: its tensors as they are (the sha256 must come out the same),
    its metadata strings, and its input clip and envelope, inferred from the metadata (command_envelope,
    input_clip) where the header has none."""
    import torch
    from train.runfiles import _c_string_value
    defs, arrays = read_header(path)
    kinds = [k[:-len("_KIND")] for k, v in defs.items() if k.endswith("_KIND") and k.startswith("GAIT_W_")]
    if len(kinds) != 1:
        raise ValueError(f"{path}: not a weight header of train/export.py")
    P = kinds[0]
    name = _c_string_value(defs[f"{P}_NAME"])
    m = re.fullmatch(r"(encoder|decoder|policy)_n(\d+)(?:_(%s))?" % "|".join(LAYOUT_TEXT), name)
    if not m:
        raise ValueError(f"{path}: {name!r} is not a network name of train/export.py")
    kind, n, layout = m.group(1), m.group(2), m.group(3) or "paper"
    p = f"gait_w_{name}"
    st = lambda k, d="": _c_string_value(defs[f"{P}_{k}"]) if f"{P}_{k}" in defs else d
    meta = dict(producer=st("PRODUCER"), data=st("DATA"), training=st("TRAINING"), final_loss=st("FINAL_LOSS"))
    mod = module_from_header(path)
    if f"{P}_IN_CLIP" in defs:
        clip = float(defs[f"{P}_IN_CLIP"].rstrip("f"))
    else:
        clip = input_clip({"data": meta["data"]}) if kind == "policy" else 0.0
    env = None
    if kind == "policy":
        if f"{P}_CMD_SOURCE" in defs:
            env = ({a: (float(defs[f"{P}_CMD_{a.upper()}_MIN"]), float(defs[f"{P}_CMD_{a.upper()}_MAX"]))
                    for a, _ in CMD_AXES}, st("CMD_SOURCE"))
        else:
            env = command_envelope({"data": meta["data"]})
    with torch.no_grad():
        sp = Spec(kind, int(n), mod.mlp, arrays[f"{p}_in_mean"], arrays[f"{p}_in_std"], arrays[f"{p}_out_scale"],
                  arrays[f"{p}_out_bias"], meta, defs[f"{P}_TRAINED"].strip() == "1", st("SOURCE"),
                  st("ENCODER_SHA256"), in_clip=clip, envelope=env, layout=layout)
    if sp.sha256 != st("SHA256"):
        raise ValueError(f"{path}: its tensors hash to {sp.sha256}, not its SHA256 {st('SHA256')}")
    if f"{P}_RECIPE" in defs:
        sp.recipe = st("RECIPE")
    return sp


def random_spec(kind, n, seed):
    """Seeded torch default initialisation; normalisation and output scale are random stand-ins (not
    data statistics), so the C test vectors exercise every term of the forward pass."""
    import torch
    from train import nets
    s = seed * 1000 + KINDS.index(kind) * 10 + n
    torch.manual_seed(s)
    mlp = {"encoder": nets.Encoder, "decoder": nets.Decoder, "policy": lambda k: nets.Policy(k).net}[kind](n)
    rng = np.random.default_rng(s)
    d = nets.dims(kind, n)
    in_mean = rng.normal(0, 0.1, d[0])
    in_std = rng.uniform(0.5, 2.0, d[0])
    if kind == "policy":
        out_scale, out_bias = np.array(nets.POLICY_SCALE), np.zeros(d[-1])
    elif kind == "decoder":
        in_mean, in_std = np.zeros(d[0]), np.ones(d[0])
        out_scale, out_bias = rng.uniform(0.5, 2.0, d[-1]), rng.normal(0, 0.1, d[-1])
    else:
        out_scale, out_bias = np.ones(d[-1]), np.zeros(d[-1])
    meta = dict(producer=f"train/export.py: seeded random initialisation (torch default init, seed {s})",
                data="none", training="none (untrained)", final_loss="n/a")
    return Spec(kind, n, mlp, in_mean, in_std, out_scale, out_bias, meta, False, f"random init, seed {s}")


# ---------------------------------------------------------------------------------------------
# C text
def c_string(s):
    out = []
    for ch in str(s):
        o = ord(ch)
        if ch in '"\\?':  # '?' too: C99 trigraphs
            out.append("\\" + ch)
        elif 32 <= o < 127:
            out.append(ch)
        else:
            out.extend(f"\\{b:03o}" for b in ch.encode("utf-8"))
    return '"' + "".join(out) + '"'


def c_float(v):
    s = "%.9g" % float(v)  # 9 significant digits round-trip every float32
    if "e" not in s and "." not in s and "n" not in s:
        s += ".0"
    return s + "f"


def c_array(name, a, per_line=8):
    vals = [c_float(v) for v in np.asarray(a, dtype=np.float32).reshape(-1)]
    lines = [", ".join(vals[i:i + per_line]) for i in range(0, len(vals), per_line)]
    return f"static const float {name}[] GAIT_ALIGNED(64) = {{\n  " + ",\n  ".join(lines) + "\n};\n"


def c_double(v):
    return repr(float(v))  # the shortest text that reads back as the same double, in C too


def envelope_text(sp):
    """"vx -0.75..1.4 m/s, vy -0.2..0.2 m/s, height 0.9..1.05 m" ("" without an envelope)."""
    if not sp.envelope:
        return ""
    env = sp.envelope[0]
    return ", ".join(f"{a} {env[a][0]:g}..{env[a][1]:g} {u}" for a, u in CMD_AXES)


def comment_safe(s):
    return str(s).replace("*/", "* /")


def header_text(sp):
    P = f"GAIT_W_{sp.name.upper()}"
    p = f"gait_w_{sp.name}"
    arch = " -> ".join(map(str, sp.dims))
    L = len(sp.w)
    o = [f"/* {sp.name}: generated by `python -m train export` (train/export.py); do not edit.",
         " * Regenerate all of weights/ with `make weights` (see train/export.py).",
         f" * {sp.kind} {arch}, hidden relu, output {sp.out_act}; {'trained' if sp.trained else 'UNTRAINED'}",
         f" * producer:   {comment_safe(sp.meta['producer'])}",
         f" * data:       {comment_safe(sp.meta['data'])}",
         f" * training:   {comment_safe(sp.meta['training'])}",
         f" * final loss: {comment_safe(sp.meta['final_loss'])}",
         f" * source:     {comment_safe(sp.source)}",
         f" * goes with:  encoder sha256 {sp.encoder_sha256 or '(not recorded)'}",
         f" * input clip: " + (f"normalised inputs clipped to +-{sp.in_clip:g}, as in training" if sp.in_clip
                               else "none (training did not clip the normalised inputs)"),
         *([f" * inputs:     the {sp.layout} layout: {LAYOUT_TEXT[sp.layout]}"] if sp.layout != "paper" else []),
         *([f" * commands:   {envelope_text(sp) or 'not recorded'}"
            + (f" ({comment_safe(sp.envelope[1])})" if sp.envelope else "")] if sp.kind == "policy" else []),
         *([f" * recipe:     sha256 {hashlib.sha256(sp.recipe.encode()).hexdigest()} (the text: {P}_RECIPE)"]
           if getattr(sp, "recipe", None) else []),
         " * Layout: w<l> is dims[l] x dims[l+1] input-major (w[i*dims[l+1] + o], torch's weight transposed).",
         " * SHA256 covers the float32 little-endian bytes of w0 b0 ... in_mean in_std out_scale out_bias. */",
         f"#ifndef {P}_H", f"#define {P}_H", '#include "gait/mlp.h"', "",
         f"#define {P}_NAME {c_string(sp.name)}",
         f"#define {P}_KIND GAIT_NET_{sp.kind.upper()}",
         f"#define {P}_LATENT {sp.n}",
         f"#define {P}_NLAYERS {L}"]
    o += [f"#define {P}_DIM{i} {d}" for i, d in enumerate(sp.dims)]
    o += [f"#define {P}_HIDDEN_ACT GAIT_ACT_RELU",
          f"#define {P}_OUT_ACT GAIT_ACT_{sp.out_act.upper()}",
          f"#define {P}_TRAINED {1 if sp.trained else 0}",
          f"#define {P}_SHA256 {c_string(sp.sha256)}",
          f"#define {P}_ENCODER_SHA256 {c_string(sp.encoder_sha256)}",
          f"#define {P}_PRODUCER {c_string(sp.meta['producer'])}",
          f"#define {P}_DATA {c_string(sp.meta['data'])}",
          f"#define {P}_TRAINING {c_string(sp.meta['training'])}",
          f"#define {P}_FINAL_LOSS {c_string(sp.meta['final_loss'])}",
          f"#define {P}_SOURCE {c_string(sp.source)}",
          f"#define {P}_IN_CLIP {c_float(sp.in_clip)}"]
    if sp.layout != "paper":  # the paper's headers name no layout (libgait reads them as the paper's)
        o.append(f"#define {P}_LAYOUT GAIT_POLICY_LAYOUT_{sp.layout.upper()}")
    if sp.kind == "policy":
        # the commands it was trained on, in gait_cmd_axis order (gait_cmd_envelope)
        env = sp.envelope[0] if sp.envelope else {a: (0.0, 0.0) for a, _ in CMD_AXES}
        for a, _ in CMD_AXES:
            o += [f"#define {P}_CMD_{a.upper()}_MIN {c_double(env[a][0])}",
                  f"#define {P}_CMD_{a.upper()}_MAX {c_double(env[a][1])}"]
        o += [f"#define {P}_CMD_SOURCE {c_string(sp.envelope[1] if sp.envelope else 'not recorded')}",
              f"#define {P}_CMD_ENVELOPE {{{1 if sp.envelope else 0}, "
              f"{{{', '.join(f'{P}_CMD_{a.upper()}_MIN' for a, _ in CMD_AXES)}}}, "
              f"{{{', '.join(f'{P}_CMD_{a.upper()}_MAX' for a, _ in CMD_AXES)}}}, {P}_CMD_SOURCE}}"]
    if getattr(sp, "recipe", None):
        # the whole recipe that produced it (train/recipe.py), and its sha256
        o += [f"#define {P}_RECIPE_SHA256 {c_string(hashlib.sha256(sp.recipe.encode()).hexdigest())}",
              f"#define {P}_RECIPE {c_string(sp.recipe)}"]
    o.append("")
    for name, a in sp.tensors():
        o.append(c_array(f"{p}_{name}", a))
    o.append(f"#endif")
    return "\n".join(o) + "\n"


def vectors(sp):
    import torch
    torch.set_num_threads(1)
    rng = np.random.default_rng(int(sp.sha256[:12], 16))
    k = N_VECTORS
    z = rng.standard_normal((k, sp.dims[0])) * 1.5
    z[0] = 0.0  # exactly the mean: the normalised input is zero
    u = (sp.in_mean.astype(np.float64) + sp.in_std.astype(np.float64) * z).astype(np.float32)
    # torch in float64 on the float32 weights and inputs, rounded to float32 at the end: the exact
    # result of the float32 network, and the same bytes on every CPU (a float32 reference would
    # depend on which kernels torch picks). The C test allows 1e-5; float32 C lands within ~2e-7.
    ref = copy.deepcopy(sp.reference()).double()
    with torch.no_grad():
        y = ref(torch.from_numpy(u.astype(np.float64))).numpy().astype(np.float32)
    return u, y


def clip_vectors(sp):
    """(clip, inputs, torch's outputs) with normalised inputs past the clip: the network's own clip, or
    TEST_CLIP when it has none (the C test then clips a copy of it). Outputs as in vectors()."""
    import torch
    clip = sp.in_clip or TEST_CLIP
    rng = np.random.default_rng(int(sp.sha256[12:24], 16))
    d = sp.dims[0]
    z = rng.standard_normal((N_CLIP_VECTORS, d))
    z[0, rng.integers(d)] = 3 * clip                          # one component far past the clip
    z[1] = np.where(np.arange(d) % 2, 1, -1) * (clip + 5)     # every component past it, both signs
    z[2] = rng.standard_normal(d) * 2 * clip                   # some past it
    z[3, :] = 0
    z[3, rng.integers(d)] = -100 * clip                       # the issue's ~1000 standard deviations
    u = (sp.in_mean.astype(np.float64) + sp.in_std.astype(np.float64) * z).astype(np.float32)
    ref = copy.deepcopy(sp.reference()).double()
    ref.in_clip = clip
    with torch.no_grad():
        y = ref(torch.from_numpy(u.astype(np.float64))).numpy().astype(np.float32)
    return clip, u, y


def vectors_text(sp):
    u, y = vectors(sp)
    clip, cu, cy = clip_vectors(sp)
    P = f"GAIT_TV_{sp.name.upper()}"
    p = f"gait_tv_{sp.name}"
    return "\n".join([
        f"/* Test vectors for weights/{sp.name}.h: {len(u)} inputs and torch's outputs (float64 forward pass of",
        " * the float32 weights, rounded to float32). Generated by `python -m train export` with the header;",
        " * do not edit. CLIP_*: inputs whose normalised values lie past +-CLIP and torch's outputs with the",
        " * normalised inputs clipped there (the header's IN_CLIP, or train/export.py's TEST_CLIP when it has none). */",
        f"#ifndef {P}_H", f"#define {P}_H", '#include "gait/mlp.h"', "",
        f"#define {P}_COUNT {len(u)}",
        f"#define {P}_SHA256 {c_string(sp.sha256)}",
        f"#define {P}_CLIP {c_float(clip)}",
        f"#define {P}_CLIP_COUNT {len(cu)}", "",
        c_array(f"{p}_in", u), c_array(f"{p}_out", y),
        c_array(f"{p}_clip_in", cu), c_array(f"{p}_clip_out", cy), "#endif", ""])


def write(sp, out):
    os.makedirs(os.path.join(out, "vectors"), exist_ok=True)
    paths = [os.path.join(out, f"{sp.name}.h"), os.path.join(out, "vectors", f"{sp.name}.h")]
    for path, text in zip(paths, (header_text(sp), vectors_text(sp))):
        tmp = path + ".tmp"
        with open(tmp, "w", newline="\n") as f:
            f.write(text)
        os.replace(tmp, path)
    return paths[0]


# ---------------------------------------------------------------------------------------------
def _pairs(items, what):
    out = {}
    for it in items or []:
        n, sep, path = it.partition("=")
        if not sep or not n.isdigit():
            raise SystemExit(f"export: --{what} wants N=CHECKPOINT, got {it!r}")
        out[int(n)] = path
    return out


def add_args(p):
    p.add_argument("checkpoints", nargs="*", help="checkpoints (or headers, written again from themselves) to export "
                                                  "(without --all: only these)")
    p.add_argument("--all", action="store_true", help="write every registered network (see the module doc)")
    p.add_argument("--ae", action="append", metavar="N=CKPT", help="autoencoder checkpoint for latent N")
    p.add_argument("--policy", action="append", metavar="N=CKPT", help="policy checkpoint for latent N")
    p.add_argument("--runs", default=os.path.join(REPO, "train", "runs"), help="where --all looks for checkpoints")
    p.add_argument("--out", default=os.path.join(REPO, "weights"), help="output folder (default weights/)")
    p.add_argument("--seed", type=int, default=0, help="base seed of the random initialisation fallback")
    p.add_argument("--replace-trained", action="store_true",
                   help="with --all: replace trained headers that have no checkpoint by the random init")
    p.add_argument("--recipe", metavar="TOML", help="record this recipe (train/recipe.py) and its sha256 in the "
                                                     "headers written (RECIPE, RECIPE_SHA256)")
    p.add_argument("--layout", choices=list(LAYOUT_TEXT),
                   help="write the policies given in this input layout, with their tensors unchanged: one of the "
                        "same inputs (paper -> mirror, turn -> turn_mirror); the header's training field says "
                        "which layout the weights were trained in")
    p.add_argument("--quiet", action="store_true")


def relayout(sp, layout):
    """The policy spec sp to run in `layout` (same inputs, so the same tensors and sha256): renamed for it, its
    metadata saying the weights were trained in another layout."""
    from train.env import obs_dim
    if sp.kind != "policy":
        raise ValueError(f"--layout {layout}: {sp.name} is not a policy")
    if obs_dim(sp.n, layout) != obs_dim(sp.n, sp.layout):
        raise ValueError(f"--layout {layout}: {sp.name} ({sp.layout}) has {obs_dim(sp.n, sp.layout)} inputs, "
                         f"the {layout} layout {obs_dim(sp.n, layout)}")
    if sp.layout != layout:
        sp.meta = dict(sp.meta, training=f"{sp.meta['training']}; trained in the {sp.layout} input layout, written "
                                         f"in the {layout} one by train/export.py --layout (the same tensors)")
        sp.layout = layout
    return sp


def main(args):
    from train import nets
    specs = []
    try:
        for path in args.checkpoints:
            specs += [from_header(path)] if str(path).endswith(".h") else from_checkpoint(path)
        if args.all:
            ae, pol = _pairs(args.ae, "ae"), _pairs(args.policy, "policy")
            have = {(s.kind, s.n) for s in specs}
            for n in nets.LATENTS:
                for kind, given, found in (("ae", ae, f"ae_n{n}/model.pt"), ("policy", pol, f"ppo_n{n}/model.pt")):
                    want = [("encoder", n), ("decoder", n)] if kind == "ae" else [("policy", n)]
                    if all(w in have for w in want):
                        continue
                    path = given.get(n) or os.path.join(args.runs, found)
                    if os.path.exists(path):
                        specs += from_checkpoint(path)
                        continue
                    if n in given:
                        raise ValueError(f"{path}: no such checkpoint")
                    for k, m in want:
                        kept = os.path.join(args.out, f"{k}_n{m}.h")
                        if trained_header(kept) and not args.replace_trained:
                            # checkpoints are not committed: never downgrade a trained header to noise; it is
                            # written again from itself (the same numbers, this export's metadata fields)
                            specs.append(from_header(kept))
                            if not args.quiet:
                                print(f"export: kept {k}_n{m}.h (trained; no checkpoint here to regenerate it from)")
                        else:
                            specs.append(random_spec(k, m, args.seed))
            # the variants of other layouts (no checkpoint of theirs is looked for): written again from themselves
            named = {s.name for s in specs}
            variant = re.compile(r"policy_n\d+_(%s)\.h" % "|".join(LAYOUT_TEXT))
            for f in sorted(os.listdir(args.out)) if os.path.isdir(args.out) else []:
                if variant.fullmatch(f) and f[:-2] not in named:
                    specs.append(from_header(os.path.join(args.out, f)))
        elif not args.checkpoints:
            print("export: give checkpoints or --all (python -m train export --help)", file=sys.stderr)
            return 2
        if getattr(args, "layout", None):
            if args.all:
                raise ValueError("--layout is for the policies given, not --all")
            specs = [relayout(sp, args.layout) for sp in specs]
    except (ValueError, KeyError, RuntimeError, OSError) as e:
        print(f"export: {e}", file=sys.stderr)
        return 1
    recipe = open(args.recipe, encoding="utf-8").read() if getattr(args, "recipe", None) else None
    for sp in specs:
        if recipe is not None or not getattr(sp, "recipe", None):
            sp.recipe = recipe
        path = write(sp, args.out)
        if not args.quiet:
            print(f"{os.path.relpath(path)}: {sp.kind} N={sp.n} {'trained' if sp.trained else 'UNTRAINED'} "
                  f"sha256 {sp.sha256[:16]} from {sp.source}")
    return 0


# ---------------------------------------------------------------------------------------------
# reading a header back (bench and tests): the tensors as float32 arrays, plus the #defines
def read_header(path):
    import re
    text = open(path).read()
    defs = dict(re.findall(r"^#define (GAIT_\w+) (.+)$", text, flags=re.M))
    arrays = {}
    for name, body in re.findall(r"static const float (\w+)\[\] GAIT_ALIGNED\(64\) = \{(.*?)\};", text, flags=re.S):
        vals = [v.strip().rstrip("f") for v in body.split(",") if v.strip()]
        arrays[name] = np.array([float(v) for v in vals], dtype=np.float32)
    return defs, arrays


def trained_header(path):
    """True if the header exists and says it holds trained weights."""
    if not os.path.exists(path):
        return False
    import re
    m = re.search(r"^#define GAIT_W_\w+_TRAINED (\d)$", open(path).read(), flags=re.M)
    return bool(m and m.group(1) == "1")


def module_from_header(path):
    """nets.Normalised rebuilt from a header: the network exactly as the C code has it."""
    import torch
    from train import nets
    defs, arrays = read_header(path)
    stem = os.path.splitext(os.path.basename(path))[0]
    P, p = f"GAIT_W_{stem.upper()}", f"gait_w_{stem}"
    nl = int(defs[f"{P}_NLAYERS"])
    d = [int(defs[f"{P}_DIM{i}"]) for i in range(nl + 1)]
    layers = []
    for l in range(nl):
        lin = nn_linear(d[l], d[l + 1], arrays[f"{p}_w{l}"].reshape(d[l], d[l + 1]).T, arrays[f"{p}_b{l}"])
        layers.append(lin)
        if l < nl - 1:
            layers.append(torch.nn.ReLU())
    act = "tanh" if defs[f"{P}_OUT_ACT"] == "GAIT_ACT_TANH" else "linear"
    clip = float(defs[f"{P}_IN_CLIP"].rstrip("f")) if f"{P}_IN_CLIP" in defs else 0.0
    return nets.Normalised(torch.nn.Sequential(*layers), arrays[f"{p}_in_mean"], arrays[f"{p}_in_std"],
                           arrays[f"{p}_out_scale"], arrays[f"{p}_out_bias"], act, in_clip=clip).eval()


def nn_linear(nin, nout, w, b):
    import torch
    lin = torch.nn.Linear(nin, nout)
    with torch.no_grad():
        lin.weight.copy_(torch.from_numpy(np.ascontiguousarray(w)))
        lin.bias.copy_(torch.from_numpy(b))
    return lin
