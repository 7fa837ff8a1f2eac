"""gaitctl sim's world: --plant and one option per gait_world field, in `gaitctl sim` and `gaitctl sim --lcm`
(one table): each option is accepted, reaches the plant and is recorded; each value out of range is refused
with one line naming the option (exit 2); falls are judged against the ground beneath the robot; the
closed-loop plant runs. What each perturbation does to the plant is tests/c/test_world.c's."""
import csv
import json
import math
import os
import re
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
GAITCTL = os.environ.get("GAITCTL", os.path.join(ROOT, "build", "gaitctl"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lcm_netns as ns  # noqa: E402

# option, a value in range, the sidecar's field and the value it must hold there
OPTIONS = [
    ("--mass-scale", "1.1", "mass_scale", 1.1),
    ("--mass-rand", "0.1", "mass_rand", 0.1),
    ("--com-rand", "0.01", "com_rand", 0.01),
    ("--friction", "0.3", "friction", 0.3),
    ("--damping-scale", "2", "damping_scale", 2.0),
    ("--armature-scale", "2", "armature_scale", 2.0),
    ("--torque-scale", "0.8", "torque_scale", 0.8),
    ("--delay-ticks", "2", "delay_ticks", 2),
    ("--torque-noise", "1", "torque_noise", 1.0),
    ("--enc-noise", "0.001", "enc_noise", 0.001),
    ("--enc-bias", "0.001", "enc_bias", 0.001),
    ("--enc-offset", "0.001", "enc_offset", 0.001),
    ("--enc-vel-noise", "0.01", "enc_vel_noise", 0.01),
    ("--ori-noise", "0.001", "ori_noise", 0.001),
    ("--ori-bias", "0.001,0,-0.002", "ori_bias", [0.001, 0.0, -0.002]),
    ("--gyro-noise", "0.01", "gyro_noise", 0.01),
    ("--gyro-bias", "0.01", "gyro_bias", [0.01, 0.01, 0.01]),
    ("--vel-noise", "0.01", "vel_noise", 0.01),
    ("--vel-bias", "0.01,0.02,0", "vel_bias", [0.01, 0.02, 0.0]),
    ("--slope-pitch", "2", "slope_pitch", math.radians(2)),
    ("--slope-roll", "-2", "slope_roll", math.radians(-2)),
    ("--rough-amp", "0.02", "rough_amplitude", 0.02),
]
# options that change nothing alone: recorded, and shown to act beside the option they qualify (against
# the same run with the reference arguments instead)
PARTNERED = [
    ("--world-seed", "7", "seed", 7, ["--mass-rand", "0.1"], []),
    ("--step-distance", "0.3", "step_distance", 0.3, ["--step-height", "0.02"], ["--step-distance", "3"]),
    ("--rough-wavelength", "0.5", "rough_wavelength", 0.5, ["--rough-amp", "0.02"], []),
    ("--ground-extent", "5", "ground_extent", 5.0, ["--rough-amp", "0.02"], []),
    ("--ground-cell", "0.05", "ground_cell", 0.05, ["--rough-amp", "0.02"], []),
]
WALK = ["--planner", "alip", "--speed", "0.5", "--duration", "0.6"]
WALK_FAR = ["--planner", "alip", "--speed", "0.5", "--duration", "2.5"]  # beyond x = 0.5 m: the stairs, the rough ground


def run(*args, timeout=120):
    return subprocess.run([GAITCTL, "sim", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def one_line_error(r, *needles):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, r.stderr
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def read_log(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], [[float(x) for x in r] for r in rows[1:]]


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    """The walk without any world option: its log, and the absence of a sidecar."""
    d = tmp_path_factory.mktemp("nominal")
    log = d / "base.csv"
    r = run(*WALK, "--log", str(log))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "world:" not in r.stdout, r.stdout
    assert not (d / "base.world.json").exists(), "no sidecar without a world option"
    return log.read_bytes()


def check_recorded(r, log, opt, val, field, want, extra=()):
    line = re.search(r"^world: (.*)$", r.stdout, re.M)
    assert line, r.stdout
    assert f"{opt} {val}" in line.group(1), line.group(1)
    side = log.with_name(log.stem + ".world.json")
    j = json.load(open(side))
    got = j["world"][field]
    if isinstance(want, list):
        assert got == pytest.approx(want, abs=1e-15), (field, got)
    else:
        assert got == pytest.approx(want, rel=1e-12, abs=1e-15), (field, got)
    assert opt in j["options"] and all(e in j["options"] for e in extra if e.startswith("--")), j["options"]
    assert j["plant"] and j["model"] and j["adapted"] is False, j
    # the log itself is the one format every log reader takes: the header, then numbers only
    head, rows = read_log(log)
    assert head[0] == "t" and len(head) == 1 + 31 + 30 + 21 and rows and all(len(x) == len(head) for x in rows)


@pytest.mark.parametrize("opt,val,field,want", OPTIONS, ids=[o[0] for o in OPTIONS])
def test_option_acts_and_is_recorded(tmp_path, nominal, opt, val, field, want):
    log = tmp_path / "run.csv"
    r = run(*WALK, opt, val, "--log", str(log))
    assert r.returncode == 0, r.stdout + r.stderr
    check_recorded(r, log, opt, val, field, want)
    assert log.read_bytes() != nominal, f"{opt} {val} changed nothing in the run"


@pytest.mark.parametrize("opt,val,field,want,partner,ref_args", PARTNERED, ids=[o[0] for o in PARTNERED])
def test_partnered_option_acts_and_is_recorded(tmp_path, opt, val, field, want, partner, ref_args):
    log, ref = tmp_path / "run.csv", tmp_path / "ref.csv"
    r0 = run(*WALK_FAR, *partner, *ref_args, "--log", str(ref))
    r = run(*WALK_FAR, *partner, opt, val, "--log", str(log))
    assert r0.returncode == 0 and r.returncode == 0, r0.stderr + r.stdout + r.stderr
    check_recorded(r, log, opt, val, field, want, partner)
    assert log.read_bytes() != ref.read_bytes(), f"{opt} {val} changed nothing beside {partner}"


# option, a value out of range (or malformed), what the one line must say
BAD = [
    ("--mass-scale", "7", "0.2..5"), ("--mass-scale", "0.1", "0.2..5"), ("--mass-rand", "1", "0..0.9"),
    ("--com-rand", "0.3", "0..0.2"), ("--friction", "0.001", "0.01..5"), ("--friction", "6", "0.01..5"),
    ("--damping-scale", "-1", "0..100"), ("--armature-scale", "101", "0..100"), ("--torque-scale", "0", "0.01..10"),
    ("--delay-ticks", "1001", "0..1000"), ("--delay-ticks", "-1", "0..1000"), ("--delay-ticks", "1.5", "not an integer"),
    ("--torque-noise", "-1", "0..1000"), ("--enc-noise", "0.6", "0..0.5"), ("--enc-bias", "-0.6", "-0.5..0.5"),
    ("--enc-offset", "0.6", "0..0.5"), ("--enc-vel-noise", "51", "0..50"), ("--ori-noise", "-0.1", "0..0.5"),
    ("--ori-bias", "0,0.7,0", "y component"), ("--ori-bias", "1,2", "three separated by commas"),
    ("--gyro-noise", "11", "0..10"), ("--gyro-bias", "0,0,-11", "z component"), ("--vel-noise", "11", "0..10"),
    ("--vel-bias", "11", "x component"), ("--slope-pitch", "30", "deg"), ("--slope-roll", "-30", "deg"),
    ("--step-height", "0.6", "-0.5..0.5"), ("--rough-amp", "0.6", "0..0.5"), ("--mass-scale", "nan", "not a number"),
    ("--world-seed", "-1", "not an integer"), ("--world-seed", "x", "not an integer"),
]


@pytest.mark.parametrize("lcm", [False, True], ids=["sim", "sim--lcm"])
@pytest.mark.parametrize("opt,val,needle", BAD, ids=[f"{o[0]}={o[1]}" for o in BAD])
def test_out_of_range_refused(opt, val, needle, lcm):
    r = run(*(["--lcm", "--stand"] if lcm else ["--stand"]), opt, val, timeout=30)
    one_line_error(r, opt, needle)


@pytest.mark.parametrize("lcm", [False, True], ids=["sim", "sim--lcm"])
def test_partner_checks(lcm):
    pre = ["--lcm", "--stand"] if lcm else ["--stand"]
    one_line_error(run(*pre, "--step-height", "0.05"), "--step-distance", "needed", "0.1..10 m")
    one_line_error(run(*pre, "--step-height", "0.05", "--step-distance", "20"), "--step-distance", "0.1..10 m")
    one_line_error(run(*pre, "--step-height", "0.05", "--step-distance", "3", "--ground-extent", "2"), "--step-distance", "0.1..2 m")
    one_line_error(run(*pre, "--rough-amp", "0.05", "--rough-wavelength", "0.05"), "--rough-wavelength", "0.1..20 m")
    one_line_error(run(*pre, "--rough-amp", "0.05", "--ground-cell", "0.001"), "--ground-cell", "0.005..1 m")
    one_line_error(run(*pre, "--rough-amp", "0.05", "--ground-extent", "100", "--ground-cell", "0.005"), "--ground-", "points")
    one_line_error(run(*pre, "--plant", "no/such/model.xml"), "--plant", "no/such/model.xml")


def test_one_option_table():
    """sim and sim --lcm list the same world options, from --plant on, and sim's list is the whole world."""
    def world_lines(args):
        r = run(*args, "--help")
        assert r.returncode == 0, r.stderr
        lines = r.stdout.splitlines()
        i = next(k for k, l in enumerate(lines) if l.strip().startswith("--plant "))
        return [l.split()[0] for l in lines[i:] if l.strip().startswith("--")]
    a, b = world_lines([]), world_lines(["--lcm"])
    assert a == b, (a, b)
    names = {o[0] for o in OPTIONS} | {o[0] for o in PARTNERED} | {"--plant", "--step-height"}
    assert set(a) == names, set(a) ^ names


def test_plant_file_same_as_controllers_copy(tmp_path):
    """--plant naming the controller's own model parses it again: the run is the same as on the copy."""
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    ra = run(*WALK, "--log", str(a))
    rb = run(*WALK, "--plant", "models/digit.xml", "--log", str(b))
    assert ra.returncode == 0 and rb.returncode == 0, rb.stdout + rb.stderr
    assert a.read_bytes() == b.read_bytes()
    assert "world: --plant models/digit.xml" in rb.stdout and (tmp_path / "b.world.json").exists()


@pytest.mark.parametrize("deg", [-4, 4])
def test_slope_walked_and_judged_against_the_terrain(tmp_path, deg):
    """ALIP walks 10 s at 0.5 m/s on a slope of 4 degrees. Downhill the base ends lower than the 0.8 m a fall
    test against z = 0 would call a fall; against the ground it stays at its height above the slope."""
    log = tmp_path / "slope.csv"
    r = run("--planner", "alip", "--speed", "0.5", "--duration", "10", "--slope-pitch", str(deg), "--log", str(log),
            timeout=300)
    assert r.returncode == 0 and "result: walked 10.00 s" in r.stdout, r.stdout + r.stderr
    head, rows = read_log(log)
    ix, iz = head.index("q_base_x"), head.index("q_base_z")
    x = [row[ix] for row in rows]
    z = [row[iz] for row in rows]
    over = [zz - xx * math.tan(math.radians(deg)) for xx, zz in zip(x, z)]
    assert x[-1] > 4.0, x[-1]
    assert min(over) > 0.9 and max(over) < 1.1, (min(over), max(over))
    if deg < 0:
        assert z[-1] < 0.8, z[-1]  # absolute height below the fall threshold, yet no fall
    m = re.search(r"velocity error: ([0-9.]+) m/s", r.stdout)
    assert m and float(m.group(1)) < 0.1, r.stdout


def test_fall_judged_over_the_ground(tmp_path):
    """Uphill at 5 degrees the commanded base height drops to 0.7 m at 7..8 s: the base sinks below 0.8 m over
    the ground while it is still more than 1 m above z = 0, and that is the fall gaitctl reports."""
    prof = tmp_path / "crouch.txt"
    prof.write_text("0 0.5 0 1.0\n7 0.5 0 1.0\n8 0.5 0 0.7\n10 0.5 0 0.7\n")
    log = tmp_path / "up.csv"
    r = run("--planner", "alip", "--profile", str(prof), "--slope-pitch", "5", "--log", str(log), timeout=300)
    assert r.returncode == 1, r.stdout + r.stderr
    m = re.search(r"^result: FELL at t = ([0-9.]+) s \(base height ([0-9.]+) m < 0.8 m\)$", r.stdout, re.M)
    assert m and 7 < float(m.group(1)) < 8.5, r.stdout
    head, rows = read_log(log)
    x, z = rows[-1][head.index("q_base_x")], rows[-1][head.index("q_base_z")]
    assert z > 1.0, z  # a fall test against z = 0 would not have fired
    assert z - x * math.tan(math.radians(5)) < 0.85, (x, z)


def test_closed_loop_plant_stand(tmp_path):
    """--plant models/digit_closed.xml --stand: the controller on its own model drives the closed-loop plant
    through the adapter. What it does: it starts at the stand height and either stands the 3 s or falls (a
    fall, exit 1, not a fault); walking on this plant is not claimed here."""
    log = tmp_path / "closed.csv"
    r = run("--plant", "models/digit_closed.xml", "--stand", "--duration", "3", "--log", str(log), timeout=300)
    assert "world: --plant models/digit_closed.xml (the plant through the adapter)" in r.stdout, r.stdout
    assert json.load(open(tmp_path / "closed.world.json"))["adapted"] is True
    stood = re.search(r"^result: stood 3.00 s$", r.stdout, re.M)
    fell = re.search(r"^result: FELL at t = ([0-9.]+) s \((.*)\)$", r.stdout, re.M)
    assert (r.returncode == 0 and stood) or (r.returncode == 1 and fell), r.stdout + r.stderr
    head, rows = read_log(log)
    t, z = [row[0] for row in rows], [row[head.index("q_base_z")] for row in rows]
    first = [zz for tt, zz in zip(t, z) if tt <= 0.5]
    assert len(first) == 26 and max(abs(zz - 1.0) for zz in first) < 0.02, first
    print(f"closed-loop plant, --stand 3 s: {'stood' if stood else 'fell at ' + fell.group(1) + ' s (' + fell.group(2) + ')'}")


_why = ns.netns_problem() or ns.bindings_problem()


@pytest.mark.skipif(_why is not None, reason=f"LCM needs a private network namespace: {_why}")
def test_sim_lcm_world(tmp_path):
    """gaitctl lcm against gaitctl sim --lcm (lockstep) in a world: the robot side applies it and records it."""
    out = tmp_path / "sim.json"
    script = ('G="$1"; U="$2"; shift 2; "$G" lcm --url "$U" --planner alip --hold-ms 2000 >/dev/null 2>&1 & P=$!; '
              'sleep 1; "$G" sim --lcm --url "$U" --lockstep --hold-ms 100 --quiet "$@"; rc=$?; '
              'kill -INT $P; wait $P; exit $rc')
    args = ["--duration", "3", "--speed", "0.5", "--json", str(out), "--slope-pitch", "-3", "--enc-noise", "0.001",
            "--delay-ticks", "1", "--world-seed", "5"]
    r = subprocess.run(ns.NETNS + ["sh", "-c", script, "sh", os.path.abspath(GAITCTL), ns.URL, *args],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "world: --world-seed 5 --delay-ticks 1 --enc-noise 0.001 --slope-pitch -3" in r.stdout, r.stdout
    j = json.load(open(out))
    assert j["started"] and not j["fell"] and j["dx"] > 0.5, j
    w = j["plant_world"]["world"]
    assert w["seed"] == 5 and w["delay_ticks"] == 1 and w["enc_noise"] == 0.001
    assert w["slope_pitch"] == pytest.approx(math.radians(-3))
    assert j["z_min"] < 1.0 - 0.5 * j["dx"] * math.tan(math.radians(3)), j  # walked down the slope


def test_robustness_quick(tmp_path):
    """make robustness's script end to end in --quick mode: a failure point found where survival drops, the
    closed-loop row, the report and the raw results with the commands, and no path of this machine in them; run
    again on the same --out it takes every run from the runs file and writes the same results."""
    env = dict(os.environ, GAITCTL=os.path.abspath(GAITCTL))
    cmd = [sys.executable, os.path.join(ROOT, "scripts", "robustness.py"), "--quick", "--quiet", "--out", str(tmp_path)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    md = (tmp_path / "ROBUSTNESS.md").read_text()
    res = json.load(open(tmp_path / "robustness_results.json"))
    lines = (tmp_path / "robustness_runs.jsonl").read_text().splitlines()
    assert (tmp_path / "robustness_survival.png").stat().st_size > 1000
    # the 25 degree slope is past ALIP's failure point, 4 degrees is not
    fp = res["failure"]["slope pitch"]["ALIP"]["up"]
    assert fp["at"] == "25" and fp["last_ok"] == "4", fp
    runs = [json.loads(x) for x in lines]
    assert len(runs) == res["info"]["runs"] and res["info"]["reused"] == 0
    assert all(x["command"].startswith("gaitctl sim ") for x in runs)
    assert any("--plant models/digit_closed.xml" in x["command"] for x in runs)
    assert "## The closed-loop plant" in md and "| ALIP | closed |" in md
    for text in (md, json.dumps(res), "\n".join(lines)):
        assert ROOT not in text and "/tmp/" not in text.replace(str(tmp_path), "")
    # resumed: nothing is run again, the results are the same
    r2 = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT, env=env)
    assert r2.returncode == 0, r2.stdout + r2.stderr
    res2 = json.load(open(tmp_path / "robustness_results.json"))
    assert res2["info"]["reused"] == len(runs), res2["info"]
    assert res2["failure"] == res["failure"] and res2["points"] == res["points"] and res2["closed"] == res["closed"]
    assert (tmp_path / "robustness_runs.jsonl").read_text().splitlines() == lines
