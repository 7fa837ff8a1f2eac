"""The latent planner's command envelope end to end: `gaitctl sim --lateral 0.3` (the N = 2 policy was
trained on v_y^d in +-0.2 m/s) is clamped to 0.2, counted at every planner step and reported in the
summary, and walks what --lateral 0.2 walks; a command inside is not clamped; ALIP is not clamped;
`gaitctl info` shows each policy's envelope and input clip."""
import os
import re
import subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
GAITCTL = os.environ.get("GAITCTL", os.path.join(ROOT, "build", "gaitctl"))
DUR = 4.0


def sim(*args):
    r = subprocess.run([GAITCTL, "sim", "--duration", str(DUR), "--seed", "0", *args], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, (r.returncode, r.stdout, r.stderr)
    return r.stdout


def distance(out):
    m = re.search(r"^distance: [0-9.]+ m \(x ([-0-9.]+), y ([-0-9.]+)\), ([0-9]+) steps$", out, re.M)
    assert m, out
    return float(m.group(1)), float(m.group(2)), int(m.group(3))


def clamps(out):
    m = re.search(r"^commands: policy_n2 envelope vx -0.75\.\.1.4, vy -0.2\.\.0.2 m/s \(height 1\.\.1 m, not "
                  r"clamped\); clamped at ([0-9]+) planner steps$", out, re.M)
    assert m, out
    return int(m.group(1))


def test_lateral_past_the_envelope_is_clamped_counted_and_reported():
    out = sim("--planner", "latent", "--latent", "2", "--lateral", "0.3")
    edge = sim("--planner", "latent", "--latent", "2", "--lateral", "0.2")
    inside = sim("--planner", "latent", "--latent", "2", "--lateral", "0.1")
    assert "result: walked" in out
    x, y, steps = distance(out)
    # every planner step of the walk (one per 20 ms, and one more at each touchdown) had its command clamped
    n = clamps(out)
    assert DUR / 0.02 <= n <= DUR / 0.02 + steps + 1, (n, steps)
    assert clamps(edge) == 0 and clamps(inside) == 0
    # the clamped command is the envelope's edge: the robot does what --lateral 0.2 makes it do (not the same
    # bits: the clamp works in the heading frame, whose yaw is not exactly 0)
    xe, ye, _ = distance(edge)
    assert abs(x - xe) < 0.05 and abs(y - ye) < 0.05, ((x, y), (xe, ye))


def test_turning_command_inside_the_envelope_is_not_clamped():
    # the command is in the turning command frame: 0.5 m/s forward stays forward in the heading frame
    # however far the robot has turned (here 1 rad), so nothing is clamped
    out = sim("--planner", "latent", "--latent", "2", "--speed", "0.5", "--yaw-rate", "0.25")
    assert "result: walked" in out
    assert clamps(out) == 0


def test_alip_is_not_clamped():
    out = sim("--planner", "alip", "--lateral", "0.3")
    assert "commands:" not in out and "result: walked" in out
    _, y, _ = distance(out)
    assert y > 0.6, y  # ALIP walks the 0.3 m/s it is given (about 3.5 s of it)


def test_info_shows_each_envelope():
    r = subprocess.run([GAITCTL, "info"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    env = re.findall(r"^    command envelope: vx ([-0-9.]+)\.\.([-0-9.]+) m/s, vy ([-0-9.]+)\.\.([-0-9.]+) m/s \(clamped\); "
                     r"height ([0-9.]+)\.\.([0-9.]+) m \(not clamped\)$", r.stdout, re.M)
    assert len(env) == 5, r.stdout
    assert env[0] == ("-0.75", "1.4", "-0.2", "0.2", "1", "1")  # policy_n2: trained at the 1.0 m base height only
    assert env[1] == env[2] == env[0]
    assert env[3] == env[0]  # policy_n2_mirror: policy_n2's weights in the mirror layout
    assert env[4] == ("-0.75", "1.4", "-0.2", "0.2", "0.9", "1.05")  # policy_n2_turn_mirror: PPO with commanded heights
    # the PPO runs record the ranges they drew; the imitation's fit (policy_n2 and its alias) has them inferred
    # from its metadata: the environment's own draw ranges and the default height
    assert len(re.findall(r"^      determined: recorded by the training run", r.stdout, re.M)) == 3
    assert len(re.findall(r"^      determined: inferred from the metadata, .* the height is the default 1 m, the only "
                          r"one it was commanded$", r.stdout, re.M)) == 2
    assert len(re.findall(r"^    input clip: ", r.stdout, re.M)) == 11


def test_status_t_counts_clamps_over_lcm(tmp_path):
    """gaitctl lcm with the latent planner, the robot (gaitctl sim --lcm --lockstep) commanding v_y 0.3 m/s on a
    real LCM bus: status_t.cmd_clamps counts the clamped planner steps; with ALIP it stays 0. status_t.speed_trim
    carries the latent planner's trim (live and within its 0.4 m/s bound: it learns from 2 s after the command
    settles, so the walk lasts 3.5 s), and zeros with ALIP."""
    import lcm_netns as ns
    why = ns.netns_problem() or ns.bindings_problem()
    if why:
        import pytest
        pytest.skip(f"LCM tests need a private network namespace: {why}")
    import json
    got, trim = {}, {}
    dur = 3.5
    for planner in ("latent", "alip"):
        out = str(tmp_path / f"{planner}.json")
        r = ns.run_driver("loop", out, str(dur), planner, "lockstep", "0.0", "0.3", timeout=300)
        assert r.returncode == 0 and os.path.exists(out), r.stdout + r.stderr
        res = json.load(open(out))
        assert res["sim"] and not res["sim"]["fell"], res["sim_stdout"] + res["sim_stderr"]
        got[planner] = res["status_last"]["cmd_clamps"]
        trim[planner] = res["status_last"]["speed_trim"]
    # 3.5 s of walking is ~175 planner steps (the robot's first commands arrive after it has started)
    assert 50 <= got["latent"] <= dur / 0.02 + 20, got
    assert got["alip"] == 0, got
    assert trim["alip"] == 0.0, trim
    assert trim["latent"] != 0 and abs(trim["latent"]) <= 0.4, trim
