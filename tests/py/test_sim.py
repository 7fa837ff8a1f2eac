"""gaitctl sim: profiles, pushes, the CSV log, the fall path, seeds. Short runs only (< 2 s simulated)."""
import csv
import math
import os
import re
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
GAITCTL = os.environ.get("GAITCTL", os.path.join(ROOT, "build", "gaitctl"))
PLAN_DT = 0.02


def run(*args, timeout=120, gaitctl=GAITCTL):
    return subprocess.run([gaitctl, "sim", *args], capture_output=True, text=True, timeout=timeout)


def one_line_error(r, needle):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, r.stderr
    assert needle in lines[0], lines[0]


def read_log(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], [[float(x) for x in r] for r in rows[1:]]


def planner_steps(tsim):
    """Planner instants 0, 0.02, ... before the end of the simulated time."""
    return math.ceil(tsim / PLAN_DT - 1e-6)


def simulated_seconds(stdout):
    m = re.search(r"^sim: .*?, ([0-9.]+) s simulated", stdout, re.M)
    assert m, stdout
    return float(m.group(1))


# --- bad input -----------------------------------------------------------------------------------

@pytest.mark.parametrize(
    "content, needle",
    [
        ("0 0.1\n", ":1: expected 'time vx vy [height]'"),
        ("# header\n0 0 0\n1 abc 0\n", ":3: expected"),
        ("0 0 0\n2 0.5 0\n1 0.5 0\n", ":3: times must be >= 0 and non-decreasing"),
        ("0 0 0 1.0\n1 0.5 0\n", ":2: either every line has a height or none does"),
        ("0 0 0 0.1\n", "height"),
        ("# only a comment\n\n", "no points"),
        ("0 0 0 1 2 3\n", ":1: expected"),
    ],
)
def test_bad_profile_file(tmp_path, content, needle):
    p = tmp_path / "prof.txt"
    p.write_text(content)
    one_line_error(run("--planner", "alip", "--profile", str(p), "--duration", "0.1"), needle)


def test_missing_profile_file(tmp_path):
    one_line_error(run("--planner", "alip", "--profile", str(tmp_path / "nope.txt")), "cannot open")


def test_profile_excludes_speed(tmp_path):
    p = tmp_path / "prof.txt"
    p.write_text("0 0 0\n")
    one_line_error(run("--planner", "alip", "--profile", str(p), "--speed", "0.3"), "exclude")


@pytest.mark.parametrize("push", ["1,2,3", "a,b,c,d", "0.5,100,0,-1", "-1,100,0,0.2", "0.5,100,0,0.2,1",
                                  "0.5;100;0;0.2", "", "0.5,100,0,0.2,"])
def test_bad_push_syntax(push):
    one_line_error(run("--planner", "alip", "--duration", "0.1", "--push", push), "--push")


def test_push_needs_value():
    one_line_error(run("--planner", "alip", "--push"), "--push needs a value")


@pytest.mark.parametrize("args, needle", [
    (["--planner", "foo"], "--planner: 'foo' is not alip or latent"),
    (["--planner", "alip", "--latent", "3"], "--latent must be 2, 4 or 8"),
    (["--planner", "alip", "--duration", "-1"], "--duration must be"),
    (["--planner", "alip", "--height", "3"], "--height must be"),
    (["--stand", "--speed", "0.5"], "--stand takes no velocity"),
])
def test_bad_options(args, needle):
    one_line_error(run(*args), needle)


def policy_trained(gaitctl=GAITCTL, n=2):
    info = subprocess.run([gaitctl, "info"], capture_output=True, text=True, timeout=60).stdout
    line = next(l for l in info.splitlines() if l.strip().startswith(f"policy_n{n} "))
    return "UNTRAINED" not in line


@pytest.fixture(scope="module")
def untrained_gaitctl(tmp_path_factory):
    """A gaitctl whose policy_n2 is a seeded random initialisation marked untrained: exported by
    `python -m train export` (no checkpoints: every network from its random init) and compiled in by
    scripts/gaitctl_with_policy.sh against the build under test (GAIT_BUILD, GAIT_MAKEVARS)."""
    d = tmp_path_factory.mktemp("untrained")
    (d / "no_runs").mkdir()
    r = subprocess.run([sys.executable, "-m", "train", "export", "--all", "--runs", str(d / "no_runs"),
                        "--out", str(d / "w"), "--seed", "11", "--quiet"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    header = (d / "w" / "policy_n2.h").read_text()
    assert "#define GAIT_W_POLICY_N2_TRAINED 0" in header
    r = subprocess.run(["bash", os.path.join(ROOT, "scripts", "gaitctl_with_policy.sh"), "2",
                        str(d / "w" / "policy_n2.h"), str(d / "c")], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    g = str(d / "c" / "gaitctl")
    sha = re.search(r'GAIT_W_POLICY_N2_SHA256 "([0-9a-f]{16})', header).group(1)
    info = subprocess.run([g, "info"], capture_output=True, text=True, timeout=60).stdout
    assert re.search(rf"policy_n2 .* UNTRAINED sha256 {sha}", info), info
    return g


def test_latent_planner_refuses_untrained_weights(untrained_gaitctl):
    # asked for by name, the latent policy refuses weights marked untrained in one line, exit 2
    r = run("--planner", "latent", "--speed", "0.3", "--duration", "0.1", gaitctl=untrained_gaitctl)
    one_line_error(r, "untrained")
    assert "--allow-untrained" in r.stderr
    assert r.stdout == ""


def test_allow_untrained_walks_the_latent_planner_on_them(untrained_gaitctl):
    r = run("--planner", "latent", "--speed", "0.3", "--duration", "0.1", "--allow-untrained",
            gaitctl=untrained_gaitctl)
    assert r.returncode == 0, r.stderr
    assert re.search(r"^sim: latent planner, 0\.100 s simulated", r.stdout, re.M), r.stdout
    assert "result: walked 0.10 s" in r.stdout
    assert "untrained" not in r.stderr, r.stderr


def test_default_planner_falls_back_to_alip_on_untrained_weights(untrained_gaitctl):
    # without --planner, untrained weights make the run walk with ALIP, with a note saying so
    r = run("--speed", "0.3", "--duration", "0.2", gaitctl=untrained_gaitctl)
    assert r.returncode == 0, r.stderr
    assert re.search(r"^sim: ALIP planner, 0\.200 s simulated", r.stdout, re.M), r.stdout
    assert "untrained" in r.stderr and "walking with the ALIP planner instead" in r.stderr, r.stderr


def test_default_planner_is_the_deployed_latent_policy():
    # `make sim` runs plain `gaitctl sim --speed 0.8`: with the committed (trained) policy_n2 that is
    # the latent planner, with no note
    assert policy_trained(), "weights/policy_n2.h is marked untrained"
    r = run("--speed", "0.3", "--duration", "0.2")
    assert r.returncode == 0, r.stderr
    assert re.search(r"^sim: latent planner, 0\.200 s simulated", r.stdout, re.M), r.stdout
    assert "ALIP planner instead" not in r.stderr, r.stderr


# --- the log -------------------------------------------------------------------------------------

def test_log_columns_and_one_row_per_planner_step(tmp_path):
    log = tmp_path / "run.csv"
    r = run("--planner", "alip", "--speed", "0.3", "--lateral", "-0.1", "--duration", "0.3", "--log", str(log))
    assert r.returncode == 0, r.stderr
    head, rows = read_log(log)
    q = [c for c in head if c.startswith("q_")]
    qd = [c for c in head if c.startswith("qd_")]
    assert len(q) == 31 and len(qd) == 30
    assert head[0] == "t" and head[1:4] == ["q_base_x", "q_base_y", "q_base_z"]
    assert head[4:8] == ["q_quat_w", "q_quat_x", "q_quat_y", "q_quat_z"]
    assert head[32:35] == ["qd_base_vx", "qd_base_vy", "qd_base_vz"]
    for c in ["cmd_vx", "cmd_vy", "cmd_height", "a_psw_x", "a_psw_y", "a_vx", "a_vy", "vbar_x", "vbar_y",
              "vwin_x", "vwin_y", "stance", "phase", "push_fx", "push_fy", "qp_iter", "fallback", "feet_dy",
              "yaw", "cmd_wz", "speed_trim"]:
        assert c in head, c
    assert len(head) == len(set(head)) == 1 + 61 + 21
    # the feet stay apart sideways (ALIP, min_step_y): the soles are 0.08 m wide
    dy = [float(row[head.index("feet_dy")]) for row in rows]
    assert min(dy) > 0.1, min(dy)
    assert all(len(row) == len(head) for row in rows)
    # one row per 50 Hz planner period of the 0.3 s simulated
    assert simulated_seconds(r.stdout) == 0.3
    assert len(rows) == planner_steps(0.3) == 15
    ts = [row[0] for row in rows]
    assert ts[0] == 0.0
    assert all(abs((b - a) - PLAN_DT) < 1e-9 for a, b in zip(ts, ts[1:]))
    col = {c: i for i, c in enumerate(head)}
    assert all(row[col["cmd_vx"]] == pytest.approx(0.3) and row[col["cmd_vy"]] == pytest.approx(-0.1)
               for row in rows)
    assert all(row[col["stance"]] in (0.0, 1.0) for row in rows)
    assert all(row[col["cmd_wz"]] == 0.0 for row in rows)  # no --yaw-rate: the heading is held
    # unit quaternion, and the first row is the stand keyframe (no --seed: no noise)
    for row in rows:
        assert sum(row[col[c]] ** 2 for c in ["q_quat_w", "q_quat_x", "q_quat_y", "q_quat_z"]) == pytest.approx(1, abs=1e-6)
    assert rows[0][col["qd_base_vx"]] == 0.0 and rows[0][col["q_base_x"]] == 0.0


def test_profile_is_piecewise_linear_with_steps(tmp_path):
    p = tmp_path / "prof.txt"
    p.write_text("# t vx vy\n0, 0, 0\n0.1 0.5 0.1  # ramp\n0.1 -0.2 0.0\n")
    log = tmp_path / "run.csv"
    r = run("--planner", "alip", "--profile", str(p), "--duration", "0.2", "--log", str(log))
    assert r.returncode == 0, r.stderr
    head, rows = read_log(log)
    col = {c: i for i, c in enumerate(head)}
    by_t = {round(row[0], 3): row for row in rows}
    assert by_t[0.0][col["cmd_vx"]] == pytest.approx(0.0)
    assert by_t[0.04][col["cmd_vx"]] == pytest.approx(0.2)
    assert by_t[0.06][col["cmd_vy"]] == pytest.approx(0.06)
    assert by_t[0.12][col["cmd_vx"]] == pytest.approx(-0.2)  # after the step, held
    assert by_t[0.12][col["cmd_vy"]] == pytest.approx(0.0)


def test_pushes_repeat_and_comma_list(tmp_path):
    log = tmp_path / "run.csv"
    r = run("--planner", "alip", "--duration", "0.3", "--log", str(log),
            "--push", "0.04,10,-5,0.04", "--push=0.2,0,7,0.02,0.2,3,0,0.02")
    assert r.returncode == 0, r.stderr
    head, rows = read_log(log)
    col = {c: i for i, c in enumerate(head)}
    f = {round(row[0], 3): (row[col["push_fx"]], row[col["push_fy"]]) for row in rows}
    assert f[0.02] == (0, 0) and f[0.04] == (10, -5) and f[0.06] == (10, -5) and f[0.08] == (0, 0)
    assert f[0.2] == (3, 7)  # overlapping pushes add
    assert f[0.22] == (0, 0)


# --- runs ----------------------------------------------------------------------------------------

def test_stand_runs():
    r = run("--stand", "--duration", "1.5")
    assert r.returncode == 0, (r.stdout, r.stderr)
    assert "result: stood 1.50 s" in r.stdout
    assert "falls: 0" in r.stdout
    assert re.search(r"tick: median [0-9.]+ us  p99 [0-9.]+ us", r.stdout)
    assert re.search(r"\(([0-9.]+)x real time\)", r.stdout)


def test_fall_ends_the_run_with_status_1(tmp_path):
    # 3000 N for 0.3 s on a 48 kg robot: no controller keeps that upright
    log = tmp_path / "run.csv"
    r = run("--stand", "--duration", "3", "--push", "0.1,3000,0,0.3", "--log", str(log))
    assert r.returncode == 1, (r.stdout, r.stderr)
    assert "result: FELL at t =" in r.stdout
    assert "falls: 1" in r.stdout
    assert re.search(r"gaitctl sim: fell at t = [0-9.]+ s: (torso (pitch|roll)|base height)", r.stderr), r.stderr
    tsim = simulated_seconds(r.stdout)
    assert tsim < 3.0
    head, rows = read_log(log)
    assert len(rows) == planner_steps(tsim)


def test_seed_is_deterministic(tmp_path):
    def logged(*extra):
        log = tmp_path / ("run%d.csv" % len(list(tmp_path.iterdir())))
        r = run("--planner", "alip", "--speed", "0.4", "--duration", "0.2", "--log", str(log), *extra)
        assert r.returncode == 0, r.stderr
        return log.read_text()

    a, b = logged("--seed", "7"), logged("--seed", "7")
    assert a == b
    c = logged("--seed", "8")
    assert c != a
    plain = logged()
    # the noise is about the keyframe: small, and absent without --seed
    ha, ra = read_log_text(a)
    hp, rp = read_log_text(plain)
    col = {k: i for i, k in enumerate(ha)}
    knee = col["q_l_knee"]
    assert ra[0][knee] != rp[0][knee]
    assert abs(ra[0][knee] - rp[0][knee]) < 0.1
    assert rp[0][col["qd_base_vx"]] == 0.0


def read_log_text(text):
    rows = list(csv.reader(text.splitlines()))
    return rows[0], [[float(x) for x in r] for r in rows[1:]]


def test_min_step_y_option_and_feet_figure(tmp_path):
    """--min-step-y and --retarget-accel: out-of-range values are one-line usage errors; the summary
    reports the feet, the clamped landing targets and the limited retargets; the
    feet figure reads the log's feet_dy and refuses a log without it."""
    one_line_error(run("--min-step-y", "1.5"), "--min-step-y")
    one_line_error(run("--retarget-accel", "-1"), "--retarget-accel")
    log = tmp_path / "run.csv"
    r = run("--planner", "alip", "--speed", "0.4", "--duration", "1.2", "--min-step-y", "0.2", "--log", str(log))
    assert r.returncode == 0, r.stderr
    m = re.search(r"^feet: lateral sole-centre distance min (-?[0-9.]+) m \(mean (-?[0-9.]+) m\); "
                  r"landing targets clamped: ([0-9]+); retargets limited: ([0-9]+)$", r.stdout, re.M)
    assert m, r.stdout
    assert 0.1 < float(m.group(1)) <= float(m.group(2)) < 0.8
    top = ROOT
    png = tmp_path / "feet.png"
    p = subprocess.run([sys.executable, "-m", "train.plot_feet", f"ALIP={log}", "--out", str(png)],
                       capture_output=True, text=True, timeout=120, cwd=top)
    assert p.returncode == 0, p.stderr
    assert png.stat().st_size > 10000
    old = tmp_path / "old.csv"
    old.write_text("t,cmd_vx,fallback\n0,0,0\n")
    p = subprocess.run([sys.executable, "-m", "train.plot_feet", f"x={old}", "--out", str(tmp_path / "x.png")],
                       capture_output=True, text=True, timeout=120, cwd=top)
    assert p.returncode == 1 and "no feet_dy column" in p.stderr, (p.returncode, p.stderr)


def test_speed_trim_option_summary_and_log(tmp_path):
    """--speed-trim and --speed-trim-settle: out-of-range values are one-line usage errors (sim and lcm); the
    latent planner's summary reports the trim and its settle time, and the log carries the trim per planner
    period, 0 with --speed-trim 0, with ALIP, and while the settle time has not run out; gaitctl lcm takes
    the same options."""
    one_line_error(run("--speed-trim", "-0.1"), "--speed-trim")
    one_line_error(run("--speed-trim", "11"), "--speed-trim")
    one_line_error(run("--speed-trim-settle", "-1"), "--speed-trim-settle")
    one_line_error(run("--speed-trim-settle", "31"), "--speed-trim-settle")
    for opt in ("--speed-trim", "--speed-trim-settle"):
        r = subprocess.run([GAITCTL, "lcm", opt, "-1"], capture_output=True, text=True, timeout=60)
        one_line_error(r, opt)
    got = {}
    for name, args in (("on", []), ("off", ["--speed-trim", "0"]), ("alip", ["--planner", "alip"]),
                       ("late", ["--speed-trim-settle", "30"])):
        log = tmp_path / f"{name}.csv"
        r = run("--speed", "0.8", "--duration", "4", "--log", str(log), *args)
        assert r.returncode == 0, r.stderr
        head, rows = read_log_text(log.read_text())
        got[name] = ([row[head.index("speed_trim")] for row in rows], r.stdout)
    trim, out = got["on"]
    m = re.search(r"^speed trim: ([-+][0-9.]+) m/s on the forward command at the end, \|trim\| at most ([0-9.]+); "
                  r"rate 0.5 1/s \(--speed-trim\), learning 2 s after the command settles", out, re.M)
    assert m, out
    assert abs(float(m.group(1)) - trim[-1]) < 1e-3 and float(m.group(2)) >= max(abs(t) for t in trim) - 1e-3
    assert 0 < max(abs(t) for t in trim) <= 0.4, max(trim)
    assert all(t == 0 for t in got["off"][0]) and "speed trim: off (--speed-trim 0)" in got["off"][1]
    assert all(t == 0 for t in got["alip"][0]) and "speed trim" not in got["alip"][1]
    assert all(t == 0 for t in got["late"][0]) and "learning 30 s after" in got["late"][1]
