"""gaitctl lcm against a simulated robot on a real LCM bus (UDP multicast), each test in its own
private network namespace (lo up, multicast routed on lo, ttl=0): no packet leaves the machine."""
import json
import os

import pytest

import lcm_netns as ns

# The closed loop of test_controller_and_robot_over_multicast, one line each:
#   WALK_SPEED  None: stand DURATION s; 0.5: "walk 5 s at 0.5 m/s"
#   PLANNER     "alip": this test is about the transport and the loop; the robust planner keeps it
#               about that (the latent policy's own walk is tests/py/test_ppo.py's)
#   REALTIME    False: the robot steps when the answer came (sim --lockstep), so the result does
#               not depend on how loaded this shared machine is; True: 1 kHz wall clock, as on hardware
WALK_SPEED = 0.5
PLANNER = "alip"
REALTIME = False
DURATION = 5.0

_why = ns.netns_problem() or ns.bindings_problem()
pytestmark = pytest.mark.skipif(_why is not None, reason=f"LCM tests need a private network namespace: {_why}")

FAULTS = ["decode", "nonfinite", "quaternion", "joint_range", "utime", "reject_storm", "state_timeout",
          "command", "tick", "signal", "base_velocity", "angular_rate", "joint_velocity", "position", "state_jump",
          "qp_failing"]
DAMP, STAND, WALK = 2, 0, 1


def driver(tmp_path, scenario, *args, timeout=180):
    out = str(tmp_path / f"{scenario}.json")
    r = ns.run_driver(scenario, out, *map(str, args), timeout=timeout)
    assert r.returncode == 0 and os.path.exists(out), f"driver {scenario} failed:\n{r.stdout}\n{r.stderr}"
    return json.load(open(out))


def test_controller_and_robot_over_multicast(tmp_path):
    res = driver(tmp_path, "loop", DURATION, PLANNER, "realtime" if REALTIME else "lockstep",
                 *([WALK_SPEED] if WALK_SPEED is not None else []), timeout=600)
    sim = res["sim"]
    assert res["controller_up"], res["controller_stderr"]
    assert sim is not None and sim["started"], res["sim_stdout"] + res["sim_stderr"]
    assert res["controller_alive_at_end"], res["controller_stderr"]
    # the controller checked every state; it answered each one or, when it had fallen behind, skipped
    # it for a newer one (how many it skips depends on the machine's load, so only a floor here)
    st = res["status_last"]
    assert st["states_received"] >= 0.98 * sim["states_published"] - 100, (st, sim)
    assert st["states_accepted"] == st["states_received"], st
    assert sim["motor_answers"] + st["states_skipped"] >= st["states_accepted"] - 5, (st, sim)
    assert sim["motor_answers"] > 0.1 * sim["states_published"], sim
    assert sim["motor_bad"] == 0 and sim["motor_damping"] == 0 and sim["hold_timeouts"] == 0, sim
    assert res["status_damping_during_run"] == 0, res["status_last"]
    assert res["status_during_last"] and res["status_during_last"]["fault_names"] == "", res["status_during_last"]
    assert "signal" in res["status_last"]["fault_names"].split(","), res["status_last"]
    # SIGINT: a damping command goes out before the controller exits, and it exits cleanly
    assert res["controller_rc"] == 0, res["controller_stderr"]
    assert any(m["mode"] == DAMP and m["state_utime"] == -1 and sum(m["kd"]) > 0 and not any(m["tau"])
               for m in res["after_signal"]), res["after_signal"]
    assert sim["lockstep_missed"] == 0, sim
    assert not sim["fell"] and sim["sim_time"] >= DURATION - 1e-3 and sim["z_min"] > 0.8, sim
    if WALK_SPEED is not None:
        assert sim["dx"] > 0.7 * WALK_SPEED * DURATION, sim
    if not REALTIME:
        # every state answered before the next step: the loop over the bus is the in-process loop
        # (`gaitctl sim`, the command applied one tick later in both), so it walks the same way
        assert sim["motor_answers"] >= lockstep_states(sim) - 2, sim
        ref_t, ref_fell, ref_dx = ns.sim_reference(DURATION, WALK_SPEED, PLANNER)
        assert not ref_fell and abs(sim["dx"] - ref_dx) < 0.02, (sim["dx"], ref_dx)


def test_fault_injection(tmp_path):
    res = driver(tmp_path, "inject")
    assert res["controller_up"]
    assert res["answered_first"] > 20
    seen = []
    for st in res["steps"]:
        name = FAULTS[st["kind"]]
        seen.append(name)
        assert st["alive"], st
        assert st["counted"], f"{st['name']} not counted as {name}"
        assert st["answers_to_bad"] == 0, f"{st['name']} was answered"
        assert not st["damping"], f"one {st['name']} latched damping"
        assert st["status"]["last_fault"].startswith(name + ":"), st["status"]["last_fault"]
        for n in seen:
            assert n in st["status"]["fault_names"].split(","), (n, st["status"]["fault_names"])
    assert [s["name"] for s in res["steps"]] == ["malformed", "truncated", "nan", "inf", "stale", "out_of_order",
                                                 "quaternion", "joint_range", "base_velocity", "angular_rate",
                                                 "joint_velocity", "position", "state_jump", "utime_min"]
    # operator DAMP: motor damping with kd > 0 and no torque; STAND resumes
    d = res["operator_damp"]
    assert d["mode"] == DAMP and sum(d["kd"]) > 0 and not any(d["tau"]) and not any(d["kp"]), d
    assert res["after_operator_damp"]["mode"] == STAND, res["after_operator_damp"]
    # a command_t with yaw_rate NaN or 1.5 rad/s: counted as a command fault, and the robot stays in STAND
    assert [b["wz"] for b in res["bad_yaw_rate"]] == ["nan", "1.5"], res["bad_yaw_rate"]
    for b in res["bad_yaw_rate"]:
        assert b["counted"], b
        assert b["status"]["last_fault"].startswith("command:") and "yaw_rate" in b["status"]["last_fault"], b
        assert not b["status"]["damping"] and b["answer"]["mode"] == STAND, b
    assert res["after_isolated"]["damping"] is False and res["answer_after_isolated"]["mode"] == STAND
    # a run of rejects: damping latched, named, and valid states are answered with damping
    storm = res["storm"]
    assert storm["status"] and storm["status"]["damping"] and storm["status"]["damping_reason"] == "reject_storm"
    a = storm["answer"]
    assert a["mode"] == DAMP and sum(a["kd"]) > 0 and not any(a["tau"]) and not any(a["kp"]), a
    assert res["after_stand"]["mode"] == STAND, "a STAND command ends damping"
    # silence: damping after the timeout, repeated while silent; states alone do not end it
    sil = res["silence"]
    assert sil["status"] and sil["status"]["damping_reason"] == "state_timeout", sil
    assert "state_timeout" in sil["status"]["fault_names"].split(",")
    # repeated at 100 Hz on a fixed schedule (the listener's own timing jitters by a few ms)
    assert sil["damping_cmds"] >= 30, sil
    iv = sorted(sil["intervals"])
    assert 0.008 < iv[len(iv) // 2] < 0.012 and iv[-1] < 0.05, iv
    assert res["after_silence"]["mode"] == DAMP, res["after_silence"]
    assert res["after_walk"]["mode"] == WALK, "a WALK command ends damping"
    assert res["alive_before_signal"]
    # SIGTERM: damping first, a last status naming the signal, a clean exit
    ex = res["exit"]
    assert ex["rc"] == 0, ex["stderr"]
    assert any(m["mode"] == DAMP and m["state_utime"] == -1 for m in ex["motor_after"]), ex["motor_after"]
    assert ex["status_after"] and "signal" in ex["status_after"][-1]["fault_names"].split(","), ex["status_after"]


TURN_SPEED, TURN_RATE, TURN_S = 0.3, 0.5, 4.0


def turning_reference(duration, speed, yaw_rate, planner="alip"):
    """The same turning walk in-process (`gaitctl sim`): (fell, dx, dy, turned rad)."""
    import re
    import subprocess
    r = subprocess.run([ns.GAITCTL, "sim", "--planner", planner, "--duration", str(duration), "--speed", str(speed),
                        "--yaw-rate", str(yaw_rate)], capture_output=True, text=True, timeout=600)
    d = re.search(r"distance: [-0-9.]+ m \(x ([-0-9.]+), y ([-0-9.]+)\)", r.stdout)
    h = re.search(r"turned (-?[0-9.]+) rad, commanded", r.stdout)
    assert d and h, r.stdout + r.stderr
    return r.returncode != 0, float(d.group(1)), float(d.group(2)), float(h.group(1))


def test_turning_over_multicast(tmp_path):
    """The operator side (gaitctl sim --lcm --yaw-rate) sends command_t.yaw_rate over the bus; the robot
    turns as the commanded heading does, and as the same walk in-process."""
    res = driver(tmp_path, "loop", TURN_S, PLANNER, "lockstep", TURN_SPEED, 0.0, TURN_RATE, timeout=600)
    sim = res["sim"]
    assert res["controller_up"] and sim is not None and sim["started"], res["sim_stdout"] + res["sim_stderr"]
    assert not sim["fell"] and sim["sim_time"] >= TURN_S - 1e-3, sim
    assert res["status_damping_during_run"] == 0 and res["status_during_last"]["fault_names"] == "", res["status_during_last"]
    assert sim["motor_answers"] >= lockstep_states(sim) - 2, sim
    # the commanded heading turns from the first walking tick: 0.5 rad/s for 4 s
    assert abs(sim["turned"] - TURN_RATE * TURN_S) < 0.1, sim
    fell, dx, dy, turned = turning_reference(TURN_S, TURN_SPEED, TURN_RATE, PLANNER)
    assert not fell
    assert abs(sim["turned"] - turned) < 0.02 and abs(sim["dx"] - dx) < 0.03 and abs(sim["dy"] - dy) < 0.03, \
        (sim["turned"], sim["dx"], sim["dy"], turned, dx, dy)
    # a left turn: the path bends to +y
    assert sim["dy"] > 0.1, sim


def lockstep_states(sim):
    """States the sim published from its first step on. Before the first command arrives it publishes
    at 1 kHz in real time, and a controller still starting (slower on a loaded machine) may answer
    only the newest of those; from then on lockstep waits for each answer."""
    assert sim["first_step_utime"] > 0, sim
    return sim["states_published"] - (sim["first_step_utime"] // 1000 - 1)


def test_logger_replay_answers_the_same(tmp_path):
    res = driver(tmp_path, "replay", 2.0, tmp_path, timeout=300)
    assert res["up"] and res["rc_a"] == 0 and res["rc_b"] == 0 and res["play_rc"] == 0, res
    sim = res["sim"]
    assert res["sim_rc"] == 0 and sim["lockstep_missed"] == 0, res["sim_stdout"]
    assert sim["motor_answers"] >= lockstep_states(sim) - 2, sim  # A ticked every state
    assert res["log_states"] >= 0.99 * sim["states_published"], res
    assert res["a_damping"] == 0, res
    # B answers every state it was played, and the answers are A's, bit for bit, as long as B saw
    # the same history (up to a state the logger missed or the bus lost, if any)
    assert res["answers_b"] >= res["replayed"] - res["lost_in_replay"], res
    assert res["common"] >= 0.99 * res["answers_a"], res
    assert res["nonzero_tau"] > 0.5 * res["common"], "the compared commands carry torque"
    assert res["common_before_gap"] >= 200, res
    assert res["mode_diff"] == 0 and res["max_abs_diff"] <= 1e-9, res
    # (past such a gap a walking robot's commands drift apart: not compared)


@pytest.mark.parametrize("args,what", [
    (["--start", "walk", "--speed", "1e308"], "v_x"), (["--start", "walk", "--vy", "-1e300"], "v_y"),
    (["--height", "99"], "height"), (["--start", "walk", "--yaw-rate", "1.5"], "yaw_rate"),
    (["--start", "walk", "--yaw-rate", "-inf"], "--yaw-rate"),
    (["--rt-priority", "100"], "--rt-priority"), (["--cpu", "4096"], "--cpu")])
def test_start_options_checked_as_commands(args, what):
    """The start options go through the command_t check: refused with one line, exit status 2."""
    import subprocess
    r = subprocess.run([ns.GAITCTL, "lcm", "--planner", "alip", "--duration", "0.1", *args], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and what in lines[0], lines
