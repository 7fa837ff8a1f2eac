"""The turning input layout on the training side: the environment's observation (built in C by
gait_latent_state_layout, the deployed planner's function) is the paper's inputs then side * wz; a
policy widened from the paper's computes exactly what it did; checkpoints and headers carry the
layout; and the C inference of a turning-layout network is torch's."""
import argparse
import ctypes as C
import os

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from conftest import GaitNet, needs_plain_libgait_so  # noqa: E402
from train import env as genv  # noqa: E402
from train import export, nets  # noqa: E402
from train.runfiles import load_policy  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BUILD = os.environ.get("GAIT_BUILD", os.path.join(REPO, "build"))


def paper_policy():
    pol, _ = load_policy(torch, os.path.join(REPO, "weights", "policy_n2.h"), 2, "test")
    return pol


def test_widen_is_the_paper_policy():
    pol = paper_policy()
    wide = nets.widen(pol, "turn")
    assert wide.layout == "turn" and nets.linears(wide.net)[0].in_features == 11
    g = torch.Generator().manual_seed(0)
    s = pol.in_mean + pol.in_std * torch.randn(64, 10, generator=g) * 2
    for wz in (-0.5, 0.0, 0.37):
        sw = torch.cat([s, torch.full((64, 1), wz)], 1)
        with torch.no_grad():
            assert torch.equal(wide(sw), pol(s))
    with pytest.raises(ValueError):
        nets.widen(wide, "turn")


def test_checkpoint_and_header_carry_the_layout(tmp_path):
    wide = nets.widen(paper_policy(), "turn")
    with torch.no_grad():  # a policy that reads wz
        nets.linears(wide.net)[0].weight[:, 10] = torch.linspace(-0.3, 0.3, 128)
    ck = tmp_path / "turn.pt"
    nets.save_policy_checkpoint(ck, wide, {"what": "test", "trained": True})
    back, _ = load_policy(torch, ck, 2, "test")
    assert back.layout == "turn"
    p = argparse.ArgumentParser()
    export.add_args(p)
    assert export.main(p.parse_args([str(ck), "--out", str(tmp_path / "w"), "--quiet"])) == 0
    h = tmp_path / "w" / "policy_n2_turn.h"
    d = export.read_header(h)[0]
    assert d["GAIT_W_POLICY_N2_TURN_LAYOUT"] == "GAIT_POLICY_LAYOUT_TURN"
    assert d["GAIT_W_POLICY_N2_TURN_DIM0"] == "11" and d["GAIT_W_POLICY_N2_TURN_NAME"] == '"policy_n2_turn"'
    # the header read back (as --init reads it, and as export re-reads it) is the checkpoint's network
    hp, _ = load_policy(torch, h, 2, "test")
    assert hp.layout == "turn"
    x = torch.randn(16, 11)
    with torch.no_grad():
        assert torch.equal(hp(x), wide(x))
    assert export.from_header(h).sha256 == export.from_checkpoint(ck)[0].sha256
    # the paper's headers name no layout
    assert not any(k.endswith("_LAYOUT") for k in export.read_header(os.path.join(REPO, "weights", "policy_n2.h"))[0])


Net = GaitNet


@needs_plain_libgait_so
def test_c_inference_of_the_turning_layout(tmp_path):
    """A turning-layout network exported by train/export.py, given to libgait's gait_net_forward, computes its
    torch reference (export's Normalised) to 1e-5, and its yaw-rate input moves the output."""
    lib = os.path.join(BUILD, "libgait.so")
    if not os.path.exists(lib):
        pytest.skip(f"{lib} not built")
    L = C.CDLL(lib)
    L.gait_net_forward.argtypes = [C.POINTER(Net), C.POINTER(C.c_float), C.POINTER(C.c_float)]
    wide = nets.widen(paper_policy(), "turn")
    with torch.no_grad():
        nets.linears(wide.net)[0].weight[:, 10] = torch.linspace(-0.5, 0.5, 128)
    sp = export.Spec("policy", 2, wide.net, wide.in_mean, wide.in_std, wide.scale, np.zeros(4, np.float32),
                     {}, True, "test", layout="turn")
    keep = [np.ascontiguousarray(a) for _, a in sp.tensors()]
    ptr = lambda a: a.ctypes.data_as(C.c_void_p)
    net = Net(name=b"policy_n2_turn", kind=2, latent_n=2, n_layers=3, dims=(C.c_int * 5)(11, 128, 128, 4, 0),
              hidden_act=1, out_act=2, layout=1)
    for l in range(3):
        net.w[l], net.b[l] = ptr(keep[2 * l]).value, ptr(keep[2 * l + 1]).value
    net.in_mean, net.in_std, net.out_scale, net.out_bias = (ptr(keep[6 + k]).value for k in range(4))
    ref = sp.reference()
    rng = np.random.default_rng(1)
    u = (sp.in_mean + sp.in_std * rng.standard_normal((12, 11)) * 1.5).astype(np.float32)
    with torch.no_grad():
        want = ref(torch.from_numpy(u).double().float()).numpy()
    ys = []
    for k in range(len(u)):
        x = np.ascontiguousarray(u[k])
        y = np.zeros(4, np.float32)
        assert L.gait_net_forward(C.byref(net), x.ctypes.data_as(C.POINTER(C.c_float)),
                                  y.ctypes.data_as(C.POINTER(C.c_float))) == 0
        assert np.allclose(y, want[k], atol=1e-5), (k, y, want[k])
        ys.append(y)
    u2 = u.copy()
    u2[:, 10] += 0.4
    with torch.no_grad():
        assert not np.allclose(ref(torch.from_numpy(u2)).numpy(), want, atol=1e-3)
    net.layout = 0  # an 11-input network read as the paper's layout is no compiled architecture
    x = np.ascontiguousarray(u[0])
    assert L.gait_net_forward(C.byref(net), x.ctypes.data_as(C.POINTER(C.c_float)),
                              np.zeros(4, np.float32).ctypes.data_as(C.POINTER(C.c_float))) != 0


@needs_plain_libgait_so
def test_environment_observation_layout():
    """Two batches with the same seed and yaw-rate draws, one per layout, step through the same states (the
    layout changes only what is observed): the turning observation is the paper's, then side * wz, with side
    the stance sign of the privileged state (+1 right stance). Per environment, side * column is the episode's
    drawn rate: within +-0.5, and constant while the command is (it changes only where v^d does)."""
    lib = os.path.join(BUILD, "libgait_env.so")
    if not os.path.exists(lib):
        pytest.skip(f"{lib} not built")
    cfg = dict(wz_min=-0.5, wz_max=0.5, threads=1, init_alip_steps=20)
    et = genv.Envs(n=2, latent=2, lib=lib, layout="turn", **cfg)
    ep = genv.Envs(n=2, latent=2, lib=lib, **cfg)
    assert et.obs_dim == 11 and ep.obs_dim == 10
    ot, op = et.reset(3), ep.reset(3)
    rates, cmds = [], []
    for t in range(60):
        assert np.array_equal(ot[:, :10], op[:, :10])
        side = et.priv()[0][:, genv.PRIV_DIM - 1]
        assert set(np.unique(side)) <= {-1.0, 1.0}
        rates.append(ot[:, 10] * side)
        a = et.expert
        ot, _, dt, _, it = et.step(a)
        op, _, dp, _, _ = ep.step(a)
        assert np.array_equal(dt, dp)
        cmds.append(it["cmd"].copy())
    r = np.array(rates)
    assert np.all(np.abs(r) <= 0.5) and np.any(np.abs(r) > 0.01)
    # the world-frame command turns with wz, so compare the rate between consecutive steps directly
    same = np.abs(np.diff(r, axis=0)) < 1e-12
    assert same.mean() > 0.9  # a new command (and rate) only every ~150 steps on average
    assert len(np.unique(np.round(r[:, 0], 12))) <= 3
    with pytest.raises(ValueError):
        genv.obs_dim(2, "sideways")


@needs_plain_libgait_so
def test_environment_observation_mirror_layout():
    """The mirror layout observes the same states as the paper's (same seed and actions): in left stance the
    observation is the paper's, in right stance only z differs (the encoder reads the mirrored state)."""
    lib = os.path.join(BUILD, "libgait_env.so")
    if not os.path.exists(lib):
        pytest.skip(f"{lib} not built")
    cfg = dict(threads=1, init_alip_steps=20)
    em, ep = genv.Envs(n=2, latent=2, lib=lib, layout="mirror", **cfg), genv.Envs(n=2, latent=2, lib=lib, **cfg)
    assert em.obs_dim == ep.obs_dim == 10
    om, op = em.reset(5), ep.reset(5)
    seen = set()
    for t in range(60):
        side = ep.priv()[0][:, genv.PRIV_DIM - 1]
        assert np.array_equal(side, em.priv()[0][:, genv.PRIV_DIM - 1])
        assert np.array_equal(om[:, 2:], op[:, 2:])
        for k, sd in enumerate(side):
            seen.add(sd)
            if sd < 0:
                assert np.array_equal(om[k, :2], op[k, :2])
            else:
                assert np.abs(om[k, :2] - op[k, :2]).max() > 1e-4
        a = ep.expert
        om, _, dm, _, _ = em.step(a)
        op, _, dp, _, _ = ep.step(a)
        assert np.array_equal(dm, dp)
    assert seen == {-1.0, 1.0}


def test_turn_recipe_plan(tmp_path):
    """train/recipes/n2_turn.toml: a fine-tune of weights/policy_n2.h in the turning layout with yaw-rate draws,
    on the build's own environment (no collect, ae or private library), exporting the screen's pick; a
    fine-tune recipe with a stage that builds a new encoder is refused."""
    import subprocess
    import sys
    run = lambda *a: subprocess.run([sys.executable, "-m", "train.recipe", *map(str, a)], cwd=REPO,
                                    capture_output=True, text=True)
    r = run(os.path.join(REPO, "train", "recipes", "n2_turn.toml"), "--dry-run", "--out", tmp_path / "dry")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    ppo = [ln for ln in lines if " -m train ppo " in ln]
    assert len(ppo) == 1 and ppo[0].endswith("--init " + os.path.join(REPO, "weights", "policy_n2.h"))
    for opt in ("--layout turn", "--wz-range -0.5 0.5", "--latent 2 ", "--lib " + BUILD):
        assert opt in ppo[0], opt
    assert not any(" -m train collect " in ln or " -m train ae " in ln for ln in lines)
    # the screen picks among the run's snapshots, and the export takes its pick
    assert any(" -m train.screen " in ln and "ppo" in ln and "--every 10" in ln for ln in lines)
    assert any(" -m train export PICK " in ln for ln in lines)
    bad = tmp_path / "bad.toml"
    bad.write_text('latent = 2\ninit = "weights/policy_n2.h"\n[ae]\nargs = []\n[[ppo]]\nuntil = 10\nargs = []\n')
    r = run(bad, "--dry-run", "--out", tmp_path / "dry2")
    assert r.returncode == 2 and "[ae] with init" in r.stderr


def test_gaitctl_policy_option(tmp_path):
    """gaitctl sim/lcm --policy NAME: a registry policy by name for the latent planner. policy_n2 by name is
    the default run exactly (byte-identical logs); a name that is no policy, or --policy with ALIP, is a
    one-line error and exit 2."""
    import subprocess
    gaitctl = os.environ.get("GAITCTL", os.path.join(BUILD, "gaitctl"))
    run = lambda *a: subprocess.run([gaitctl, *map(str, a)], capture_output=True, text=True, timeout=300)
    logs = []
    for extra in ([], ["--policy", "policy_n2"]):
        log = tmp_path / f"log{len(logs)}.csv"
        r = run("sim", "--speed", "0.4", "--yaw-rate", "0.3", "--duration", "1.5", "--seed", "1", "--log", log, *extra)
        assert r.returncode == 0, r.stderr
        logs.append(log.read_bytes())
    assert logs[0] == logs[1]
    for cmd, args, msg in (("sim", ["--policy", "encoder_n2"], "no policy named 'encoder_n2'"),
                           ("sim", ["--policy", "policy_n3"], "no policy named 'policy_n3'"),
                           ("sim", ["--planner", "alip", "--policy", "policy_n2"], "--policy is the latent planner's"),
                           ("lcm", ["--policy", "nope"], "no policy named 'nope'"),
                           ("lcm", ["--planner", "alip", "--policy", "policy_n2"], "--policy is the latent planner's")):
        r = run(cmd, *args, "--duration", "0.1")
        assert r.returncode == 2 and msg in r.stderr and len(r.stderr.strip().splitlines()) == 1, (cmd, args, r.stderr)


@pytest.mark.parametrize("layout,dim", [("mirror", 10), ("turn_mirror", 11)])
def test_mirror_layouts_round_trip_through_checkpoint_and_header(tmp_path, layout, dim):
    """The mirror layouts have the paper's inputs (and turn_mirror the yaw rate): --init of the paper's
    policy keeps its weights; the checkpoint and the header (policy_n2_<layout>.h, <P>_LAYOUT) carry the
    layout, and the header read back is the same network."""
    pol = paper_policy()
    m = nets.widen(pol, layout)
    assert m.layout == layout and nets.linears(m.net)[0].in_features == dim
    assert torch.equal(nets.linears(m.net)[0].weight[:, :10], nets.linears(pol.net)[0].weight)
    ck = tmp_path / f"{layout}.pt"
    nets.save_policy_checkpoint(ck, m, {"what": "test", "trained": True})
    assert load_policy(torch, ck, 2, "test")[0].layout == layout
    p = argparse.ArgumentParser()
    export.add_args(p)
    assert export.main(p.parse_args([str(ck), "--out", str(tmp_path / "w"), "--quiet"])) == 0
    h = tmp_path / "w" / f"policy_n2_{layout}.h"
    P = f"GAIT_W_POLICY_N2_{layout.upper()}"
    d = export.read_header(h)[0]
    assert d[f"{P}_LAYOUT"] == f"GAIT_POLICY_LAYOUT_{layout.upper()}" and d[f"{P}_DIM0"] == str(dim)
    hp, _ = load_policy(torch, h, 2, "test")
    assert hp.layout == layout
    x = torch.randn(8, dim)
    with torch.no_grad():
        assert torch.equal(hp(x), m(x))
    assert export.from_header(h).sha256 == export.from_checkpoint(ck)[0].sha256
    assert genv.obs_dim(2, layout) == dim


def test_export_layout_writes_the_same_tensors_in_another_layout(tmp_path):
    """python -m train export HEADER --layout mirror: policy_n2_mirror.h with policy_n2.h's tensors (the same
    sha256), its layout named, and its training field saying where the weights were trained; a layout of
    other inputs, or a network that is not a policy, is refused."""
    assert set(export.LAYOUT_TEXT) == set(genv.LAYOUTS) - {"paper"}  # every other layout is described
    p = argparse.ArgumentParser()
    export.add_args(p)
    src = os.path.join(REPO, "weights", "policy_n2.h")
    assert export.main(p.parse_args([src, "--layout", "mirror", "--out", str(tmp_path), "--quiet"])) == 0
    d = export.read_header(tmp_path / "policy_n2_mirror.h")[0]
    P = "GAIT_W_POLICY_N2_MIRROR"
    assert d[f"{P}_LAYOUT"] == "GAIT_POLICY_LAYOUT_MIRROR"
    assert d[f"{P}_SHA256"] == export.read_header(src)[0]["GAIT_W_POLICY_N2_SHA256"]
    assert "trained in the paper input layout" in d[f"{P}_TRAINING"]
    assert export.main(p.parse_args([src, "--layout", "turn", "--out", str(tmp_path / "t"), "--quiet"])) == 1
    enc = os.path.join(REPO, "weights", "encoder_n2.h")
    assert export.main(p.parse_args([enc, "--layout", "mirror", "--out", str(tmp_path / "e"), "--quiet"])) == 1
    assert not (tmp_path / "t").exists() and not (tmp_path / "e").exists()


def test_mirror_variant_walks_straight_where_policy_n2_drifts(tmp_path):
    """gaitctl sim --policy policy_n2_mirror (policy_n2's weights, its encoder reading the mirrored state in right
    stance) at 0.25 m/s: its landings are mirror images and it holds its line, where policy_n2's are not and it
    drifts sideways (docs/RESULTS.md sections 1-2)."""
    import subprocess
    gaitctl = os.environ.get("GAITCTL", os.path.join(BUILD, "gaitctl"))
    out = {}
    for pol in ("policy_n2", "policy_n2_mirror"):
        log = tmp_path / f"{pol}.csv"
        r = subprocess.run([gaitctl, "sim", "--policy", pol, "--speed", "0.25", "--duration", "10", "--seed", "0",
                            "--log", str(log)], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        names = log.read_text().splitlines()[0].split(",")
        a = np.loadtxt(log, delimiter=",", skiprows=1)
        col = lambda c: a[:, names.index(c)]
        k = col("t") > 3
        yaw = col("yaw")[k]
        vy = -np.sin(yaw) * col("qd_base_vx")[k] + np.cos(yaw) * col("qd_base_vy")[k]  # heading frame
        st, py = col("stance")[k], col("a_psw_y")[k]
        out[pol] = (vy.mean(), py[st == 0].mean() + py[st == 1].mean())
    (vy_p, asym_p), (vy_m, asym_m) = out["policy_n2"], out["policy_n2_mirror"]
    assert abs(vy_m) < 0.04 and abs(vy_m) < 0.5 * abs(vy_p), out
    assert abs(asym_m) < 0.03 and abs(asym_m) < 0.5 * abs(asym_p), out


def test_turning_variant_circles_without_crabbing(tmp_path):
    """gaitctl sim --policy policy_n2_turn_mirror (the deployed turning variant: it reads the yaw rate, its encoder
    the mirrored state) on a 2 m circle at 0.5 m/s for 20 s: the fitted circle's radius is within 0.15 m of 2,
    closer to it than policy_n2's (which reads no yaw rate), and its centre within 0.3 m of where it is asked,
    walking forward along the path: under 0.1 m/s sideways in the heading frame (docs/RESULTS.md section 6)."""
    import subprocess
    gaitctl = os.environ.get("GAITCTL", os.path.join(BUILD, "gaitctl"))
    prof = tmp_path / "circle.txt"
    prof.write_text("# columns: time vx vy wz\n0 0 0 0\n1.5 0.5 0 0.25\n")
    got = {}
    for pol in ("policy_n2", "policy_n2_turn_mirror"):
        log = tmp_path / f"{pol}.csv"
        r = subprocess.run([gaitctl, "sim", "--policy", pol, "--profile", str(prof), "--duration", "20", "--seed", "0",
                            "--log", str(log)], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        names = log.read_text().splitlines()[0].split(",")
        a = np.loadtxt(log, delimiter=",", skiprows=1)
        col = lambda c: a[a[:, 0] > 3.5, names.index(c)]
        x, y, yaw = col("q_base_x"), col("q_base_y"), col("yaw")
        c = np.linalg.lstsq(np.c_[2 * x, 2 * y, np.ones_like(x)], x * x + y * y, rcond=None)[0]  # circle fit
        vy = -np.sin(yaw) * col("qd_base_vx") + np.cos(yaw) * col("qd_base_vy")
        got[pol] = (np.sqrt(c[2] + c[0] ** 2 + c[1] ** 2), np.hypot(c[0], c[1] - 2.0), vy.mean())
    radius, off, vy = got["policy_n2_turn_mirror"]
    assert abs(radius - 2.0) < 0.15 and off < 0.3 and abs(vy) < 0.1, got
    assert abs(radius - 2.0) < abs(got["policy_n2"][0] - 2.0), got
