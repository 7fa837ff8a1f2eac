"""train/export.py: torch checkpoints -> weight headers. Deterministic, metadata present, untrained flag,
hashes that match the tensors, and headers that compute what the checkpoint's torch modules compute."""
import argparse
import filecmp
import hashlib
import os

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from conftest import GaitNet, needs_plain_libgait_so  # noqa: E402
from train import export, nets  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
WEIGHTS = os.path.join(REPO, "weights")
NAMES = [f"{k}_n{n}" for n in nets.LATENTS for k in export.KINDS]


def run_export(*argv):
    p = argparse.ArgumentParser()
    export.add_args(p)
    return export.main(p.parse_args([*argv, "--quiet"]))


def defines(path):
    return export.read_header(path)[0]


def ae_checkpoint(path, n=2, seed=3, poison=False):
    """A checkpoint exactly as train/ae.py writes it (trained or not is irrelevant to export)."""
    torch.manual_seed(seed)
    ae = nets.Autoencoder(n)
    if poison:
        with torch.no_grad():
            ae.encoder[0].weight[0, 0] = float("nan")
    rng = np.random.default_rng(seed)
    mean = rng.normal(0, 0.5, 61).astype(np.float32)
    std = rng.uniform(0.1, 3.0, 61).astype(np.float32)
    meta = {"what": f"autoencoder 61-128-64-32-{n}", "command": "python -m train ae --latent 2", "git": "abc123",
            "data": "/data/gaits.npz", "data_sha256": "f" * 64, "samples_train": 32000, "epochs": 400,
            "epochs_done": 400, "batch": 128, "lr": 1e-3, "wall_s": 612.5, "device": "cpu",
            "loss_train": 0.00123, "loss_heldout": 0.00234}
    torch.save({"kind": "autoencoder", "latent": n, "state_dict": ae.state_dict(),
                "encoder": ae.encoder.state_dict(), "decoder": ae.decoder.state_dict(),
                "mean": torch.from_numpy(mean), "std": torch.from_numpy(std), "meta": meta}, path)
    return ae, mean, std


@pytest.fixture(scope="module")
def random_exports(tmp_path_factory):
    a, b = tmp_path_factory.mktemp("a"), tmp_path_factory.mktemp("b")
    empty = tmp_path_factory.mktemp("runs")
    assert run_export("--all", "--runs", str(empty), "--out", str(a)) == 0
    assert run_export("--all", "--runs", str(empty), "--out", str(b)) == 0
    return a, b


def test_random_init_is_deterministic(random_exports):
    a, b = random_exports
    for name in NAMES:
        for sub in ("", "vectors"):
            pa, pb = os.path.join(a, sub, f"{name}.h"), os.path.join(b, sub, f"{name}.h")
            assert filecmp.cmp(pa, pb, shallow=False), f"{sub}/{name}.h differs between two exports"


def test_committed_untrained_headers_are_current(random_exports):
    """The committed untrained headers are exactly what `make weights` regenerates."""
    a, _ = random_exports
    for name in NAMES:
        committed = os.path.join(WEIGHTS, f"{name}.h")
        if defines(committed)[f"GAIT_W_{name.upper()}_TRAINED"] == "1":
            continue
        assert filecmp.cmp(committed, os.path.join(a, f"{name}.h"), shallow=False), f"weights/{name}.h is stale"


def test_untrained_flag_and_metadata(random_exports):
    a, _ = random_exports
    for name in NAMES:
        d = defines(os.path.join(a, f"{name}.h"))
        P = f"GAIT_W_{name.upper()}"
        assert d[f"{P}_TRAINED"] == "0"
        for key in ("PRODUCER", "DATA", "TRAINING", "FINAL_LOSS", "SOURCE", "SHA256"):
            assert len(d[f"{P}_{key}"].strip('"')) > 0, key
        assert "random" in d[f"{P}_PRODUCER"]


@pytest.mark.parametrize("name", NAMES)
def test_committed_hash_matches_tensors(name):
    d, arrays = export.read_header(os.path.join(WEIGHTS, f"{name}.h"))
    P, p = f"GAIT_W_{name.upper()}", f"gait_w_{name}"
    nl = int(d[f"{P}_NLAYERS"])
    order = [f"{t}{l}" for l in range(nl) for t in ("w", "b")] + ["in_mean", "in_std", "out_scale", "out_bias"]
    h = hashlib.sha256(b"".join(arrays[f"{p}_{k}"].astype("<f4").tobytes() for k in order)).hexdigest()
    assert d[f"{P}_SHA256"].strip('"') == h
    vd = export.read_header(os.path.join(WEIGHTS, "vectors", f"{name}.h"))[0]
    assert vd[f"GAIT_TV_{name.upper()}_SHA256"] == d[f"{P}_SHA256"], "test vectors are for other weights"


def test_checkpoint_export_deterministic_and_faithful(tmp_path):
    ck = tmp_path / "model.pt"
    ae, mean, std = ae_checkpoint(ck)
    outs = []
    for k in range(2):
        out = tmp_path / f"out{k}"
        assert run_export(str(ck), "--out", str(out)) == 0
        outs.append(out)
    for name in ("encoder_n2", "decoder_n2"):
        for sub in ("", "vectors"):
            assert filecmp.cmp(outs[0] / sub / f"{name}.h", outs[1] / sub / f"{name}.h", shallow=False)
        d = defines(outs[0] / f"{name}.h")
        P = f"GAIT_W_{name.upper()}"
        assert d[f"{P}_TRAINED"] == "1"
        assert "400/400 epochs" in d[f"{P}_TRAINING"] and "612.5 s" in d[f"{P}_TRAINING"]
        assert "0.00123" in d[f"{P}_FINAL_LOSS"] and "held-out 0.00234" in d[f"{P}_FINAL_LOSS"]
        # an absolute path outside the repository is recorded by its name only
        assert "gaits.npz" in d[f"{P}_DATA"] and "/data/" not in d[f"{P}_DATA"]
        assert "git abc123" in d[f"{P}_PRODUCER"]
    # the decoder records the encoder it belongs to
    assert defines(outs[0] / "decoder_n2.h")["GAIT_W_DECODER_N2_ENCODER_SHA256"] == \
        defines(outs[0] / "encoder_n2.h")["GAIT_W_ENCODER_N2_SHA256"]
    # the header computes what train/ae.py's model does, in raw units
    enc = export.module_from_header(outs[0] / "encoder_n2.h")
    dec = export.module_from_header(outs[0] / "decoder_n2.h")
    x = torch.from_numpy((mean + std * np.random.default_rng(1).standard_normal((64, 61))).astype(np.float32))
    with torch.no_grad():
        z_ref = ae.encoder((x - torch.from_numpy(mean)) / torch.from_numpy(std))
        xhat_ref = ae.decoder(z_ref) * torch.from_numpy(std) + torch.from_numpy(mean)
        assert torch.allclose(enc(x), z_ref, atol=1e-5)
        assert torch.allclose(dec(z_ref), xhat_ref, atol=1e-4)


def test_policy_checkpoint_trained_flag(tmp_path):
    torch.manual_seed(0)
    pol = nets.Policy(4)
    for trained in (False, True):
        ck = tmp_path / f"pol{trained}.pt"
        nets.save_policy_checkpoint(ck, pol, {"what": "ppo", "iterations_done": 0 if not trained else 50,
                                              "trained": trained, "final_loss": 0.5, "encoder_sha256": "ab" * 32})
        out = tmp_path / f"o{trained}"
        assert run_export(str(ck), "--out", str(out)) == 0
        assert defines(out / "policy_n4.h")["GAIT_W_POLICY_N4_TRAINED"] == ("1" if trained else "0")
        assert defines(out / "policy_n4.h")["GAIT_W_POLICY_N4_ENCODER_SHA256"] == '"' + "ab" * 32 + '"'
    m = export.module_from_header(out / "policy_n4.h")
    s = torch.randn(16, 12)
    with torch.no_grad():
        assert torch.allclose(m(s), pol(s), atol=1e-6)


def test_all_keeps_trained_header_without_checkpoint(tmp_path):
    ck = tmp_path / "model.pt"
    ae_checkpoint(ck, n=4)
    out = tmp_path / "w"
    assert run_export(str(ck), "--out", str(out)) == 0
    before = (out / "encoder_n4.h").read_bytes()
    empty = tmp_path / "runs"
    empty.mkdir()
    assert run_export("--all", "--runs", str(empty), "--out", str(out)) == 0
    assert (out / "encoder_n4.h").read_bytes() == before
    assert defines(out / "encoder_n2.h")["GAIT_W_ENCODER_N2_TRAINED"] == "0"  # the others got the random init
    # ...and --all picks the checkpoint up from runs/ae_n4/model.pt
    (empty / "ae_n4").mkdir()
    os.replace(ck, empty / "ae_n4" / "model.pt")
    assert run_export("--all", "--runs", str(empty), "--out", str(tmp_path / "w2")) == 0
    assert defines(tmp_path / "w2" / "decoder_n4.h")["GAIT_W_DECODER_N4_TRAINED"] == "1"


def test_non_finite_checkpoint_is_refused(tmp_path, capsys):
    ck = tmp_path / "bad.pt"
    ae_checkpoint(ck, poison=True)
    assert run_export(str(ck), "--out", str(tmp_path / "o")) == 1
    assert "non-finite" in capsys.readouterr().err
    assert not (tmp_path / "o" / "encoder_n2.h").exists()


def test_clip_and_envelope_recorded(tmp_path):
    """A policy checkpoint's input clip and command envelope reach its header (IN_CLIP, CMD_*); without them
    the clip is the one its data string records and the envelope is inferred, and CMD_SOURCE says so. The
    header's network clips normalised inputs as PPO's training does (Policy.forward(clip=...))."""
    torch.manual_seed(1)
    pol = nets.Policy(2)
    env = {"vx": [-0.5, 1.2], "vy": [-0.15, 0.25], "height": [0.95, 1.0]}
    ck = tmp_path / "a.pt"
    nets.save_policy_checkpoint(ck, pol, {"what": "ppo", "iterations_done": 5, "trained": True, "obs_clip": 10.0,
                                          "command_envelope": env})
    assert run_export(str(ck), "--out", str(tmp_path / "a")) == 0
    h = tmp_path / "a" / "policy_n2.h"
    d = defines(h)
    assert d["GAIT_W_POLICY_N2_IN_CLIP"] == "10.0f"
    got = {a: (float(d[f"GAIT_W_POLICY_N2_CMD_{a.upper()}_MIN"]), float(d[f"GAIT_W_POLICY_N2_CMD_{a.upper()}_MAX"]))
           for a in ("vx", "vy", "height")}
    assert got == {a: tuple(v) for a, v in env.items()}
    assert d["GAIT_W_POLICY_N2_CMD_SOURCE"] == '"recorded by the training run"'
    assert d["GAIT_W_POLICY_N2_CMD_ENVELOPE"].startswith("{1, {GAIT_W_POLICY_N2_CMD_VX_MIN")
    # the header computes the training's clipped forward pass, which differs from the unclipped one there
    m = export.module_from_header(h)
    s = pol.in_mean + pol.in_std * torch.tensor([[30.0, -25, 0, 0.5, -11, 12, 0, 0, 3, 1000]])
    with torch.no_grad():
        assert torch.allclose(m(s), pol(s, clip=10.0), atol=1e-6)
        assert not torch.allclose(m(s), pol(s), atol=1e-3)
    # an older checkpoint: the clip from the data string, the envelope inferred (heights from the data too)
    old = tmp_path / "b.pt"
    nets.save_policy_checkpoint(old, pol, {"what": "ppo", "iterations_done": 5, "trained": True,
                                           "data": "env; normalised inputs clipped to +-7.5 in training; commanded "
                                                   "base heights U[0.9, 1.05] m from iteration 3"})
    assert run_export(str(old), "--out", str(tmp_path / "b")) == 0
    d = defines(tmp_path / "b" / "policy_n2.h")
    assert d["GAIT_W_POLICY_N2_IN_CLIP"] == "7.5f"
    assert (float(d["GAIT_W_POLICY_N2_CMD_VX_MIN"]), float(d["GAIT_W_POLICY_N2_CMD_VX_MAX"])) == export.LEGACY_DRAW["vx"]
    assert (float(d["GAIT_W_POLICY_N2_CMD_HEIGHT_MIN"]), float(d["GAIT_W_POLICY_N2_CMD_HEIGHT_MAX"])) == (0.9, 1.05)
    assert "inferred" in d["GAIT_W_POLICY_N2_CMD_SOURCE"]
    # no clip recorded: none; the autoencoder halves have no clip and no envelope
    nets.save_policy_checkpoint(old, pol, {"what": "imitate", "epochs_done": 5, "trained": True})
    assert run_export(str(old), "--out", str(tmp_path / "c")) == 0
    d = defines(tmp_path / "c" / "policy_n2.h")
    assert d["GAIT_W_POLICY_N2_IN_CLIP"] == "0.0f"
    assert (float(d["GAIT_W_POLICY_N2_CMD_HEIGHT_MIN"]), float(d["GAIT_W_POLICY_N2_CMD_HEIGHT_MAX"])) == (1.0, 1.0)
    ae_checkpoint(tmp_path / "ae.pt")
    assert run_export(str(tmp_path / "ae.pt"), "--out", str(tmp_path / "d")) == 0
    d = defines(tmp_path / "d" / "encoder_n2.h")
    assert d["GAIT_W_ENCODER_N2_IN_CLIP"] == "0.0f" and not any("_CMD_" in k for k in d)


@pytest.mark.parametrize("name", [f"policy_n{n}" for n in nets.LATENTS])
def test_header_rewritten_from_itself(tmp_path, name):
    """A committed header exported again from its own contents is the same file: the tensors byte for byte and
    every metadata field (what `make weights` does to a trained header it has no checkpoint for). A header
    without the clip and envelope fields gets them, and only them."""
    src = os.path.join(WEIGHTS, f"{name}.h")
    assert run_export(src, "--out", str(tmp_path)) == 0
    assert (tmp_path / f"{name}.h").read_bytes() == open(src, "rb").read()
    # the same header with the fields taken out: they come back, nothing else changes
    P = f"GAIT_W_{name.upper()}"
    lines = open(src).read().split("\n")
    stripped = [ln for ln in lines if not ln.startswith((f"#define {P}_IN_CLIP", f"#define {P}_CMD_"))
                and not ln.startswith((" * input clip:", " * commands:"))]
    old = tmp_path / "old" / f"{name}.h"
    old.parent.mkdir()
    old.write_text("\n".join(stripped))
    assert run_export(str(old), "--out", str(tmp_path / "again")) == 0
    d_new, a_new = export.read_header(tmp_path / "again" / f"{name}.h")
    d_src, a_src = export.read_header(src)
    assert d_new[f"{P}_SHA256"] == d_src[f"{P}_SHA256"]
    assert all(np.array_equal(a_new[k], a_src[k]) for k in a_src)
    for k in (f"{P}_IN_CLIP", *[f"{P}_CMD_{a.upper()}_{e}" for a in ("vx", "vy", "height") for e in ("MIN", "MAX")]):
        assert d_new[k] == d_src[k], k


@needs_plain_libgait_so
def test_c_clips_as_torch(tmp_path):
    """The C inference (libgait.so's gait_net_forward, called on the registry's policy_n2 with the clip set to
    10) agrees with torch's clipped forward pass (the training's rule, Policy.forward(clip=10)) on inputs whose
    normalised values lie far past the clip; without the clip both give the unclipped output."""
    import ctypes as C
    lib = os.path.join(os.environ.get("GAIT_BUILD", os.path.join(REPO, "build")), "libgait.so")
    if not os.path.exists(lib):
        pytest.skip(f"{lib} not built")
    L = C.CDLL(lib)

    Net = GaitNet

    L.gait_net_find.argtypes = [C.c_int, C.c_int, C.POINTER(C.POINTER(Net))]
    L.gait_net_forward.argtypes = [C.POINTER(Net), C.POINTER(C.c_float), C.POINTER(C.c_float)]
    p = C.POINTER(Net)()
    assert L.gait_net_find(2, 2, C.byref(p)) == 0
    net = p.contents
    d = defines(os.path.join(WEIGHTS, "policy_n2.h"))
    # the mirror reads the registry as the header has it (so the layout is the C one, envelope included)
    assert net.name == b"policy_n2" and list(net.dims)[:4] == [10, 128, 128, 4]
    assert net.sha256.decode() == d["GAIT_W_POLICY_N2_SHA256"].strip('"')
    assert net.in_clip == float(d["GAIT_W_POLICY_N2_IN_CLIP"].rstrip("f"))
    assert net.envelope.known == 1 and net.envelope.hi[1] == float(d["GAIT_W_POLICY_N2_CMD_VY_MAX"])
    assert net.envelope.source.decode() in d["GAIT_W_POLICY_N2_CMD_SOURCE"]
    ref = export.module_from_header(os.path.join(WEIGHTS, "policy_n2.h"))
    z = np.array([[30.0, -25, 0, 0.5, -11, 12, 0, 0, 3, 1000], [-1000, 0, 0, 0, 0, 0, 0, 0, 0, 0],
                  [11, -11, 10.5, -10.5, 50, -50, 1, -1, 9.9, -9.9]], dtype=np.float64)
    u = (ref.in_mean.numpy().astype(np.float64) + ref.in_std.numpy().astype(np.float64) * z).astype(np.float32)
    pol = nets.Policy(2)
    pol.net = ref.mlp
    pol.in_mean.copy_(ref.in_mean)
    pol.in_std.copy_(ref.in_std)
    pol.scale.copy_(ref.out_scale)
    for clip in (10.0, 0.0):
        cp = Net.from_buffer_copy(net)
        cp.in_clip = clip
        with torch.no_grad():
            want = pol(torch.from_numpy(u), clip=clip or None).numpy()
        for k in range(len(u)):
            x = np.ascontiguousarray(u[k])
            y = np.zeros(4, np.float32)
            assert L.gait_net_forward(C.byref(cp), x.ctypes.data_as(C.POINTER(C.c_float)),
                                      y.ctypes.data_as(C.POINTER(C.c_float))) == 0
            assert np.allclose(y, want[k], atol=1e-5), (clip, k, y, want[k])
    with torch.no_grad():
        assert not np.allclose(pol(torch.from_numpy(u), clip=10.0).numpy(), pol(torch.from_numpy(u)).numpy(), atol=1e-3)
