"""gaitctl lcm beside gaitctl sim --lcm in real time (1 kHz wall clock, not lockstep), each walk a
fresh pair of processes in a private network namespace: 20 s at 0.5 m/s, five in a row, without a
fall, (a) with the default options (a stall past the hold window may latch damping, no other fault),
(b) with a CPU-bound process per core beside them and the real-time options on both, (c) with a 2 ms
one-way delay on the motor commands (applied in the robot's receive path: this kernel has no netem) and
the real-time options; (b) and (c) also without any damping or fault. (a) is skipped on a machine whose
load average is over twice its CPU count: plain processes get no real-time guarantee there."""
import json
import os

import pytest

import lcm_netns as ns

RUNS = 5
DURATION = 20.0
SPEED = 0.5
OVERLOAD = 2.0  # the default-options variant runs only below this load average per CPU

_why = ns.netns_problem() or ns.bindings_problem()
pytestmark = pytest.mark.skipif(_why is not None, reason=f"LCM tests need a private network namespace: {_why}")


def summary(r):
    s, st = r["sim"] or {}, r["status_during_last"] or {}
    return (f"fell={s.get('fell')} t={s.get('sim_time')} dx={s.get('dx')} overruns={s.get('overruns')} "
            f"late_max_us={s.get('late_max_us')} hold_timeouts={s.get('hold_timeouts')} rtt_p99_us={s.get('rtt_p99_us')} "
            f"rtt_max_us={s.get('rtt_max_us')} | controller: misses={st.get('deadline_misses')} "
            f"skipped={st.get('states_skipped')} missing={st.get('states_missing')} udp_drops={st.get('udp_drops')} "
            f"worst_tick_us={st.get('tick_us_worst')} faults='{st.get('fault_names')}'")


@pytest.mark.parametrize("name,hogs,delay_ms,rt", [("default", 0, 0, 0), ("cpu_hogs_rt", 1, 0, 1),
                                                  ("delay_2ms_rt", 0, 2, 1)])
def test_realtime_walks(tmp_path, name, hogs, delay_ms, rt):
    load, ncpu = os.getloadavg()[0], os.cpu_count() or 1
    if not rt and load > OVERLOAD * ncpu:
        # without SCHED_FIFO the robot side is one runnable process among many, so it wakes up as late as the
        # scheduler pleases: what that measures is the machine's load, not the loop.
        pytest.skip(f"load average {load:.1f} on {ncpu} CPUs: plain processes have no real-time guarantee on an "
                    f"oversubscribed machine (the real-time variants are the test under load)")
    out = str(tmp_path / f"rt_{name}.json")
    r = ns.run_driver("rt", out, str(RUNS), str(DURATION), str(SPEED), str(hogs), str(delay_ms), str(rt),
                      timeout=RUNS * (DURATION * 5 + 90))
    assert r.returncode == 0 and os.path.exists(out), f"driver failed:\n{r.stdout}\n{r.stderr}"
    res = json.load(open(out))
    lines = [summary(x) for x in res["runs"]]
    print(f"\n{name}:\n  " + "\n  ".join(lines))
    assert len(res["runs"]) == RUNS
    for i, x in enumerate(res["runs"]):
        sim = x["sim"]
        why = f"run {i + 1} of {RUNS} ({name}): {lines[i]}\n{x['sim_stdout']}{x['sim_stderr']}{x['controller_stderr']}"
        assert x["controller_up"] and x["controller_alive_at_end"] and x["controller_rc"] == 0, why
        assert sim is not None and sim["started"] and x["sim_rc"] == 0, why
        assert not sim["fell"] and sim["sim_time"] >= DURATION - 1e-3 and sim["z_min"] > 0.8, why
        assert sim["dx"] > 0.8 * SPEED * DURATION, why
        assert sim["motor_bad"] == 0, why
        assert x["status_during_last"] is not None, why
        faults = set(filter(None, x["status_during_last"]["fault_names"].split(",")))
        if rt:
            assert sim["motor_damping"] == 0 and sim["hold_timeouts"] == 0, why
            assert x["status_damping_during_run"] == 0 and not faults, why
        else:
            # plain processes on a shared virtual machine can be descheduled past the 50 ms hold window; either
            # side must then damp (the loop until the next operator command, the robot by itself), as they do.
            # What must not happen is a fall (above) or any other fault; the real-time variants allow no
            # damping at all.
            assert faults <= {"state_timeout"}, why
        assert sim["delay_ms"] == delay_ms and sim["rt_priority"] == (80 if rt else 0), why
