"""Scenarios for the LCM tests, run inside a private network namespace by lcm_netns.run_driver:
    lcm_driver.py loop   OUT.json DURATION PLANNER realtime|lockstep [SPEED [YAW_RATE]]
                                                     controller + simulated robot over multicast
    lcm_driver.py inject OUT.json                    fault-injection client against the controller
    lcm_driver.py replay OUT.json DURATION LOGDIR    lcm-logger records, lcm-logplayer replays
    lcm_driver.py rt     OUT.json RUNS DURATION SPEED HOGS DELAY_MS RT
                                                     RUNS real-time walks in a row, each a fresh
                                                     controller and robot; HOGS: a CPU-bound process
                                                     per core beside them; RT: the real-time options
Each writes what it observed to OUT.json; the test files make the assertions."""
import json
import math
import os
import random
import signal
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lcm  # noqa: E402
from lcm_netns import GAITCTL, URL, Listener, stand_qpos  # noqa: E402
from libgait import command_t, motor_command_t, state_t, status_t  # noqa: E402,F401


def start_controller(*extra):
    """gaitctl lcm on the test bus; the ALIP planner unless extra names one (the latent one refuses
    untrained weights)."""
    planner = [] if "--planner" in extra else ["--planner", "alip"]
    return subprocess.Popen([GAITCTL, "lcm", "--url", URL, *planner, *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def stop(p, sig=signal.SIGINT, timeout=10):
    if p.poll() is None:
        p.send_signal(sig)
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
    return p.returncode, out, err


def status_dict(s):
    return {k: getattr(s, k) for k in ("mode", "damping", "damping_reason", "fault_names", "last_fault",
                                        "states_received", "states_accepted", "states_skipped", "states_missing",
                                        "udp_drops", "motor_commands_sent", "damping_sent", "deadline_misses",
                                        "late_us_max", "tick_us_worst", "qp_iter_max", "qp_fallbacks",
                                        "faults_seen", "planner", "latent_n", "tick_us_mean", "cmd_clamps", "speed_trim")} | {
        "fault_count": list(s.fault_count), "late_hist": list(s.late_hist)}


def motor_dict(m):
    return {"state_utime": m.state_utime, "mode": m.mode, "tau": list(m.tau), "kp": list(m.kp),
            "kd": list(m.kd), "q_target": list(m.q_target), "qd_target": list(m.qd_target)}


def scenario_loop(out, duration, planner, realtime, speed=None, vy=None, yaw_rate=None):
    lis = Listener(["GAIT_MOTOR", "GAIT_STATUS"])
    # hold windows sized for a shared, loaded machine (the defaults, 50 ms, are a robot's own timeout)
    ctl = start_controller("--hold-ms", "100" if realtime else "2000", "--planner", planner)
    up = lis.wait_for("GAIT_STATUS", lambda s: True, timeout=10)
    sim_json = out + ".sim.json"
    args = [GAITCTL, "sim", "--lcm", "--url", URL, "--duration", str(duration), "--quiet", "--json", sim_json,
            "--hold-ms", "100"] + ([] if realtime else ["--lockstep"])
    args += ["--speed", str(speed)] if speed is not None else ["--stand"]
    args += ["--vy", str(vy)] if vy is not None else []
    args += ["--yaw-rate", str(yaw_rate)] if yaw_rate is not None else []
    sim = subprocess.run(args, capture_output=True, text=True, timeout=duration * 10 + 60)
    t_sim_end = time.monotonic() - 0.01  # the controller times out once the robot is gone
    alive = ctl.poll() is None
    t_sig = time.monotonic()
    rc, cout, cerr = stop(ctl)
    time.sleep(0.1)
    lis.close()
    motors = lis.get("GAIT_MOTOR")
    statuses = lis.get("GAIT_STATUS")
    during = [m for t, m in lis.msgs["GAIT_STATUS"] if t < t_sim_end]
    after = [m for t, m in lis.msgs["GAIT_MOTOR"] if t >= t_sig]
    res = {"controller_up": up is not None, "controller_alive_at_end": alive, "controller_rc": rc,
           "controller_stdout": cout, "controller_stderr": cerr[-2000:], "sim_rc": sim.returncode,
           "sim_stdout": sim.stdout, "sim_stderr": sim.stderr[-2000:],
           "sim": json.load(open(sim_json)) if os.path.exists(sim_json) else None,
           "n_motor": len(motors), "n_status": len(statuses),
           "status_last": status_dict(statuses[-1]) if statuses else None,
           "status_damping_during_run": sum(1 for s in during if s.damping),
           "status_during_last": status_dict(during[-1]) if during else None,
           "after_signal": [motor_dict(m) for m in after]}
    json.dump(res, open(out, "w"))


class Streamer:
    """The robot's side for the injection test: good states at about 1 kHz from a thread. Faults
    go in between through inject(), under the same lock, so their utimes are placed exactly."""

    def __init__(self, q0):
        import threading
        self.pub = lcm.LCM(URL)
        self.q0 = q0
        self.utime = 1_000_000
        self.last_good = None
        self.lock = threading.Lock()
        self.running = True
        self.paused = False
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def state(self, utime):
        s = state_t()
        s.utime = utime
        s.qpos = list(self.q0)
        s.qvel = [0.0] * 30
        s.contact_valid = False
        s.contact = [False, False]
        return s

    def _run(self):
        while self.running:
            with self.lock:
                if not self.paused:
                    self.utime += 1000
                    self.pub.publish("GAIT_STATE", self.state(self.utime).encode())
                    self.last_good = self.utime
            time.sleep(0.001)

    def inject(self, make):
        """make(streamer) returns a state_t or raw bytes; sent between two good states."""
        with self.lock:
            m = make(self)
            self.pub.publish("GAIT_STATE", m if isinstance(m, bytes) else m.encode())
            return None if isinstance(m, bytes) else m.utime

    def close(self):
        self.running = False
        self.t.join(2)


def scenario_inject(out):
    q0 = stand_qpos()
    lis = Listener(["GAIT_MOTOR", "GAIT_STATUS"])
    ctl = start_controller("--hold-ms", "100", "--max-rejects", "5", "--status-hz", "50")
    res = {"controller_up": lis.wait_for("GAIT_STATUS", lambda s: True, timeout=10) is not None, "steps": []}
    pub = lcm.LCM(URL)
    rob = Streamer(q0)

    def answers(pred, since):
        with lis.lock:
            return [m for t, m in lis.msgs["GAIT_MOTOR"] if t >= since and pred(m)]

    def last_answer(since):
        time.sleep(0.05)
        a = answers(lambda m: m.state_utime > 0, since)
        return motor_dict(a[-1]) if a else None

    def command(mode, vx=0.0):
        c = command_t()
        c.utime = rob.utime
        c.mode = mode
        c.v_x, c.v_y, c.height = vx, 0.0, 0.0
        pub.publish("GAIT_COMMAND", c.encode())

    def fresh(**kw):
        def make(r):
            s = r.state(r.utime + 500)  # between two good states
            for k, v in kw.items():
                arr, i = k.rsplit("_", 1)
                getattr(s, arr)[int(i)] = v
            return s
        return make

    def step(name, kind, make):
        t0 = time.monotonic()
        before = lis.wait_for("GAIT_STATUS", lambda s: True, since=t0, timeout=2)
        nb = before.fault_count[kind] if before else 0
        bad_utime = rob.inject(make)
        st = lis.wait_for("GAIT_STATUS", lambda s: s.fault_count[kind] > nb, since=t0, timeout=2)
        time.sleep(0.05)
        # a stale utime repeats a good state's: count answers sent after the injection only
        n_bad = len(answers(lambda m: m.state_utime == bad_utime, t0 + 1e-4)) if bad_utime is not None else 0
        if name == "stale":
            n_bad -= 1 if any(True for _ in answers(lambda m: m.state_utime == bad_utime, t0 + 1e-4)) else 0
        res["steps"].append({"name": name, "kind": kind, "counted": st is not None,
                             "status": status_dict(st) if st else None, "answers_to_bad": n_bad,
                             "damping": st.damping if st else None, "alive": ctl.poll() is None})

    time.sleep(0.2)
    res["answered_first"] = len(answers(lambda m: m.state_utime > 0, 0))
    rnd = random.Random(5)
    step("malformed", status_t.FAULT_DECODE, lambda r: bytes(rnd.getrandbits(8) for _ in range(120)))
    step("truncated", status_t.FAULT_DECODE, lambda r: r.state(r.utime + 500).encode()[:-9])
    step("nan", status_t.FAULT_NONFINITE, fresh(qvel_4=float("nan")))
    step("inf", status_t.FAULT_NONFINITE, fresh(qpos_15=float("inf")))
    step("stale", status_t.FAULT_UTIME, lambda r: r.state(r.last_good))
    step("out_of_order", status_t.FAULT_UTIME, lambda r: r.state(r.last_good - 20000))

    def quat(r):
        s = r.state(r.utime + 500)
        s.qpos[3:7] = [x * 1.3 for x in s.qpos[3:7]]
        return s
    step("quaternion", status_t.FAULT_QUATERNION, quat)
    step("joint_range", status_t.FAULT_JOINT_RANGE, fresh(qpos_10=9.0))  # left knee far outside its range
    step("base_velocity", status_t.FAULT_BASE_VELOCITY, fresh(qvel_0=1e6))
    step("angular_rate", status_t.FAULT_ANGULAR_RATE, fresh(qvel_4=-1e3))
    step("joint_velocity", status_t.FAULT_JOINT_VELOCITY, fresh(qvel_12=1e4))
    step("position", status_t.FAULT_POSITION, fresh(qpos_0=1e300))
    step("state_jump", status_t.FAULT_STATE_JUMP, fresh(qpos_2=q0[2] + 0.4))
    step("utime_min", status_t.FAULT_UTIME, lambda r: r.state(-2**63))
    time.sleep(0.05)
    st = lis.wait_for("GAIT_STATUS", lambda s: True, since=time.monotonic(), timeout=2)
    res["after_isolated"] = status_dict(st) if st else None
    res["answer_after_isolated"] = last_answer(time.monotonic())

    # operator DAMP: answered with motor damping (kd > 0), until STAND
    command(command_t.MODE_DAMP)
    time.sleep(0.05)
    res["operator_damp"] = last_answer(time.monotonic())
    command(command_t.MODE_STAND)
    time.sleep(0.05)
    res["after_operator_damp"] = last_answer(time.monotonic())

    # a WALK command_t whose yaw rate is not finite, or past the bound: a counted command fault, ignored
    res["bad_yaw_rate"] = []
    for wz in (float("nan"), 1.5):
        t0 = time.monotonic()
        before = lis.wait_for("GAIT_STATUS", lambda s: True, since=t0, timeout=2)
        nb = before.fault_count[status_t.FAULT_COMMAND] if before else 0
        c = command_t()
        c.utime = rob.utime
        c.mode = command_t.MODE_WALK
        c.v_x, c.v_y, c.height, c.yaw_rate = 0.2, 0.0, 0.0, wz
        pub.publish("GAIT_COMMAND", c.encode())
        st = lis.wait_for("GAIT_STATUS", lambda s: s.fault_count[status_t.FAULT_COMMAND] > nb, since=t0, timeout=2)
        res["bad_yaw_rate"].append({"wz": repr(wz), "counted": st is not None, "status": status_dict(st) if st else None,
                                    "answer": last_answer(time.monotonic())})

    # a run of rejects latches damping; states are answered with damping until STAND
    t0 = time.monotonic()
    with rob.lock:
        for k in range(6):
            s = rob.state(rob.utime + 100 + k)
            s.qvel[0] = float("nan")
            rob.pub.publish("GAIT_STATE", s.encode())
    st = lis.wait_for("GAIT_STATUS", lambda s: s.damping, since=t0, timeout=2)
    res["storm"] = {"status": status_dict(st) if st else None, "answer": last_answer(time.monotonic())}
    command(command_t.MODE_STAND)
    time.sleep(0.05)
    res["after_stand"] = last_answer(time.monotonic())

    # silence: damping after the timeout, repeated while silent
    rob.paused = True
    t0 = time.monotonic()
    time.sleep(0.5)
    st = lis.wait_for("GAIT_STATUS", lambda s: s.damping, since=t0, timeout=2)
    with lis.lock:
        rep = [t for t, m in lis.msgs["GAIT_MOTOR"] if t >= t0 and m.state_utime == -1 and m.mode == command_t.MODE_DAMP]
    res["silence"] = {"status": status_dict(st) if st else None, "damping_cmds": len(rep),
                      "intervals": [b - a for a, b in zip(rep, rep[1:])]}
    rob.paused = False
    res["after_silence"] = last_answer(time.monotonic())
    command(command_t.MODE_WALK, 0.2)
    time.sleep(0.05)
    res["after_walk"] = last_answer(time.monotonic())
    res["alive_before_signal"] = ctl.poll() is None
    rob.close()

    t_sig = time.monotonic()
    rc, cout, cerr = stop(ctl, signal.SIGTERM)
    time.sleep(0.1)
    lis.close()
    res["exit"] = {"rc": rc, "stdout": cout, "stderr": cerr[-2000:],
                   "motor_after": [motor_dict(m) for t, m in lis.msgs["GAIT_MOTOR"] if t >= t_sig],
                   "status_after": [status_dict(m) for t, m in lis.msgs["GAIT_STATUS"] if t >= t_sig]}
    json.dump(res, open(out, "w"))


def gaps(utimes, step=1000):
    """The runs of missing 1 kHz states in sorted utimes, as [first missing utime, count] pairs."""
    return [[a + step, (b - a) // step - 1] for a, b in zip(utimes, utimes[1:]) if b - a > step]


def read_log(path):
    ev = {"GAIT_STATE": [], "GAIT_MOTOR": []}
    for e in lcm.EventLog(path, "r"):
        if e.channel == "GAIT_STATE":
            ev["GAIT_STATE"].append(state_t.decode(e.data).utime)
        elif e.channel == "GAIT_MOTOR":
            ev["GAIT_MOTOR"].append(motor_command_t.decode(e.data))
    return ev


def scenario_replay(out, duration, logdir):
    """Records a closed-loop run with lcm-logger, then replays the robot's messages into a fresh
    controller B with lcm-logplayer; B must answer each state as A did. The robot runs in lockstep,
    so A ticked every state it published (its summary says so) and the set A ticked is known."""
    log = os.path.join(logdir, "run.lcmlog")
    logger = subprocess.Popen(["lcm-logger", "-f", "-q", "--lcm-url", URL, log], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    lis = Listener(["GAIT_MOTOR", "GAIT_STATUS"])
    time.sleep(0.3)
    ctl = start_controller("--hold-ms", "2000")
    up = lis.wait_for("GAIT_STATUS", lambda s: True, timeout=10)  # every logged state reaches it
    sim_json = os.path.join(logdir, "sim.json")
    # lockstep, but no faster than real time: unbounded (6x real time here), lcm-logger lost runs of
    # 5-25 states whenever the machine was busy with something else
    sim = subprocess.run([GAITCTL, "sim", "--lcm", "--url", URL, "--duration", str(duration), "--quiet",
                          "--lockstep", "--max-rtf", "1", "--hold-ms", "100", "--speed", "0.3", "--json", sim_json],
                         capture_output=True, text=True, timeout=duration * 20 + 60)
    rc_a, out_a, _ = stop(ctl)
    time.sleep(0.3)
    _, _, logger_err = stop(logger)
    lis.close()
    rec = read_log(log)
    # B gets the states A answered, with the commands, at the logged times
    answered = {m.state_utime for m in rec["GAIT_MOTOR"] if m.state_utime > 0}
    replay = os.path.join(logdir, "answered.lcmlog")
    w = lcm.EventLog(replay, "w", overwrite=True)
    for e in lcm.EventLog(log, "r"):
        if e.channel == "GAIT_COMMAND" or (e.channel == "GAIT_STATE" and state_t.decode(e.data).utime in answered):
            w.write_event(e.timestamp, e.channel, e.data)
    w.close()
    lis = Listener(["GAIT_MOTOR", "GAIT_STATUS"])
    ctl = start_controller("--hold-ms", "2000", "--no-skip")
    up_b = lis.wait_for("GAIT_STATUS", lambda s: True, timeout=10)
    play = subprocess.run(["lcm-logplayer", "--lcm-url", URL, "-s", "1.6", replay],
                          capture_output=True, text=True, timeout=duration * 20 + 60)
    time.sleep(0.5)
    rc_b, out_b, err_b = stop(ctl)
    lis.close()
    a = {m.state_utime: m for m in rec["GAIT_MOTOR"] if m.state_utime > 0}
    b = {m.state_utime: m for m in lis.get("GAIT_MOTOR") if m.state_utime > 0}
    # From the robot's first step on, A ticked every state (lockstep: the robot waited for each answer).
    # One of those the logger missed (state or answer), or a replayed one B did not get, changes
    # B's history from there on (warm starts, filters): identical before it, not compared after.
    logged = set(rec["GAIT_STATE"])
    simres = json.load(open(sim_json)) if os.path.exists(sim_json) else {}
    u0, u1 = (simres.get("first_step_utime", 0), max(answered)) if answered else (0, -1)
    missing = [u for u in range(u0, u1 + 1, 1000) if u not in logged or u not in answered]
    lost = sorted(u for u in answered if u in logged and u not in b)
    cut = min(missing[:1] + lost[:1] + [float("inf")])
    common = sorted(set(a) & set(b))
    diff = {"exact": 0.0, "after": 0.0}
    mode_diff = 0
    for u in common:
        d = max(max(abs(x - y) for x, y in zip(getattr(a[u], f), getattr(b[u], f)))
                for f in ("tau", "kp", "kd", "q_target", "qd_target"))
        k = "exact" if u < cut else "after"
        diff[k] = max(diff[k], d)
        if d > 1e-9 and "first_diff" not in diff:
            diff["first_diff"] = (common.index(u), u, d)
        mode_diff += a[u].mode != b[u].mode
    res = {"up": up is not None and up_b is not None, "sim_rc": sim.returncode, "sim_stdout": sim.stdout,
           "sim": json.load(open(sim_json)) if os.path.exists(sim_json) else None,
           "rc_a": rc_a, "rc_b": rc_b, "out_a": out_a, "out_b": out_b, "err_b": err_b[-1000:], "play_rc": play.returncode,
           "play_stderr": play.stderr[-1000:], "logger_stderr": logger_err[-1000:],
           "log_states": len(rec["GAIT_STATE"]), "answers_a": len(a),
           "log_gaps": gaps(sorted(rec["GAIT_STATE"])),
           "replayed": len(answered & logged),
           "answers_b": len(b), "common": len(common), "missing_in_log": len(missing), "lost_in_replay": len(lost),
           "common_before_gap": sum(1 for u in common if u < cut), "first_diff": diff.get("first_diff"),
           "max_abs_diff": diff["exact"], "max_abs_diff_after_gap": diff["after"], "mode_diff": mode_diff,
           "a_damping": sum(1 for m in rec["GAIT_MOTOR"] if m.mode == command_t.MODE_DAMP and m.state_utime > 0),
           "nonzero_tau": sum(1 for u in common if any(abs(x) > 1e-6 for x in a[u].tau))}
    json.dump(res, open(out, "w"))


def hogs(n, seconds):
    """n CPU-bound processes at the default priority, each ending by itself after `seconds`."""
    code = f"import time\nt = time.monotonic() + {seconds}\nwhile time.monotonic() < t: pass\n"
    return [subprocess.Popen([sys.executable, "-c", code]) for _ in range(n)]


def scenario_rt(out, runs, duration, speed, n_hogs, delay_ms, rt):
    """Real-time walks: controller and robot at 1 kHz wall clock, with the default hold windows."""
    ncpu = os.cpu_count() or 1
    ctl_rt, sim_rt = [], []
    if rt:
        ctl_rt = ["--rt-priority", "80", "--mlock", "--keep-awake"] + (["--cpu", "1"] if ncpu > 1 else [])
        sim_rt = ["--rt-priority", "80", "--mlock", "--keep-awake"] + (["--cpu", "0"] if ncpu > 1 else [])
    res = {"runs": [], "ncpu": ncpu, "hogs": n_hogs, "delay_ms": delay_ms, "rt": rt}
    for i in range(runs):
        hog = hogs(n_hogs * ncpu, duration + 15) if n_hogs else []
        lis = Listener(["GAIT_STATUS", "GAIT_STATE"])
        ctl = start_controller("--planner", "alip", *ctl_rt)
        up = lis.wait_for("GAIT_STATUS", lambda s: True, timeout=20)
        sim_json = f"{out}.sim{i}.json"
        args = [GAITCTL, "sim", "--lcm", "--url", URL, "--duration", str(duration), "--quiet", "--json", sim_json,
                "--speed", str(speed), "--delay-ms", str(delay_ms), *sim_rt]
        sim = subprocess.run(args, capture_output=True, text=True, timeout=duration * 5 + 60)
        alive = ctl.poll() is None
        rc, cout, cerr = stop(ctl)
        for h in hog:
            h.kill()
            h.wait()
        time.sleep(0.1)
        lis.close()
        # the robot's last state: the controller times out after it, while the robot process exits
        states = lis.msgs["GAIT_STATE"]
        t_sim_end = states[-1][0] if states else 0.0
        during = [m for t, m in lis.msgs["GAIT_STATUS"] if t < t_sim_end]
        res["runs"].append({
            "controller_up": up is not None, "controller_alive_at_end": alive, "controller_rc": rc,
            "controller_stdout": cout, "controller_stderr": cerr[-2000:], "sim_rc": sim.returncode,
            "sim_stdout": sim.stdout, "sim_stderr": sim.stderr[-2000:],
            "sim": json.load(open(sim_json)) if os.path.exists(sim_json) else None,
            "status_damping_during_run": sum(1 for s in during if s.damping),
            "status_during_last": status_dict(during[-1]) if during else None})
    json.dump(res, open(out, "w"))


if __name__ == "__main__":
    which, out = sys.argv[1], sys.argv[2]
    if which == "loop":
        scenario_loop(out, float(sys.argv[3]), sys.argv[4], sys.argv[5] == "realtime",
                      float(sys.argv[6]) if len(sys.argv) > 6 else None,
                      float(sys.argv[7]) if len(sys.argv) > 7 else None,
                      float(sys.argv[8]) if len(sys.argv) > 8 else None)
    elif which == "inject":
        scenario_inject(out)
    elif which == "replay":
        scenario_replay(out, float(sys.argv[3]), sys.argv[4])
    elif which == "rt":
        scenario_rt(out, int(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5]), int(sys.argv[6]),
                    float(sys.argv[7]), sys.argv[8] == "1")
    else:
        sys.exit(f"unknown scenario {which}")
