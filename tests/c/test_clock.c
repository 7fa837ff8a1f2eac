/* The controller's clock comes from the states' utime, not from counting ticks.
 * (1) Every other state skipped: the plant steps 2 ms between ticks and the utime says so (what a
 *     controller that falls behind sees on the LCM bus); it still walks 5 s at 0.5 m/s, with the
 *     step cadence and the 50 Hz planner schedule in real time.
 * (2) Clock errors: a utime that goes backwards or jumps absurdly ahead is GAIT_E_REJECTED and
 *     changes nothing; big gaps are clamped; a reset restarts the clock. */
#include <math.h>
#include <stdint.h>
#include <string.h>
#include "gait/gait.h"
#include "gait/plant.h"
#include "testlib.h"

typedef struct {
  int fell, failed, steps, bad_dt;
  long fallbacks, allocs, ticks, planner_steps;
  double v_mean, tilt_max, qp_us_max;
} walk_result;


/* Stand 0.5 s, then walk at vx for walk_s, the plant stepping step_ms between ticks. utime_ms: how
 * far the state's utime advances per tick (step_ms: honest; 1 with step_ms 2: a clock that counts
 * ticks, i.e. the old controller's view). v_mean over the last 2 s. */
static walk_result run(gait_model *gm, gait_data *gd, gait_plant *plant, int step_ms, int utime_ms,
                       double vx, double walk_s) {
  walk_result r;
  memset(&r, 0, sizeof r);
  double q0[GAIT_NQ];
  gait_stand_pose(gm, q0);
  gait_plant_reset(plant, q0, NULL);
  gait_state s;
  gait_output out;
  memset(&out, 0, sizeof out);
  gait_plant_state(plant, &s);
  if (gait_reset(gm, gd, &s)) { r.failed = 1; return r; }
  gait_command cmd = {GAIT_MODE_STAND, 0, 0, 1.0, 0};
  const int n_stand = 500 / step_ms, n = n_stand + (int)lround(walk_s * 1000 / step_ms);
  const int n_avg = 2000 / step_ms;
  double x_avg0 = 0;
  int stance = -1;
  for (int k = 0; k < n; k++) {
    if (k == n_stand) { cmd.mode = GAIT_MODE_WALK; cmd.vx = vx; }
    gait_plant_state(plant, &s);
    s.utime = (int64_t)k * utime_ms * 1000;
    if (k == n - n_avg) x_avg0 = s.qpos[0];
    if (k > n_stand + 50) alloc_count_begin();
    int rc = gait_tick(gm, gd, &s, &cmd, &out);
    if (k > n_stand + 50) r.allocs += alloc_count_end();
    if (rc && rc != GAIT_E_QP) { r.failed = 1; break; }
    if (k > 0 && out.dt != utime_ms * 1e-3) r.bad_dt++;
    if (k >= n_stand && out.planner_ran) r.planner_steps++;
    if (out.stance != stance && k > n_stand) r.steps++;
    stance = out.stance;
    r.ticks++;
    r.qp_us_max = fmax(r.qp_us_max, out.qp_us);
    gait_plant_set_torque(plant, out.tau);
    if (gait_plant_step(plant, step_ms * 1e-3)) { r.failed = 1; break; }
    gait_plant_state(plant, &s);
    double roll, pitch;
    gait_roll_pitch(s.qpos + 3, &roll, &pitch);
    r.tilt_max = fmax(r.tilt_max, fmax(fabs(roll), fabs(pitch)));
    if (gait_fall_test(s.qpos, 0.0) != GAIT_UPRIGHT) { r.fell = 1; break; }
  }
  r.fallbacks = out.fallbacks;
  r.v_mean = (s.qpos[0] - x_avg0) / 2.0;
  return r;
}

static void report(const char *what, const walk_result *r) {
  printf("%s: %ld ticks, steps %d, planner steps %ld, mean vx %.3f m/s (last 2 s), tilt max %.3f rad, "
         "fallbacks %ld, allocations %ld, fell %d, failed %d, qp_us max %.0f\n", what, r->ticks, r->steps,
         r->planner_steps, r->v_mean, r->tilt_max, r->fallbacks, r->allocs, r->fell, r->failed, r->qp_us_max);
}

/* One tick of a standing robot with the state's utime set to ut. */
static int tick_at(gait_model *gm, gait_data *gd, gait_plant *plant, int64_t ut, gait_output *out) {
  gait_state s;
  gait_plant_state(plant, &s);
  s.utime = ut;
  gait_command cmd = {GAIT_MODE_STAND, 0, 0, 1.0, 0};
  memset(out, 0, sizeof *out);
  return gait_tick(gm, gd, &s, &cmd, out);
}

static void clock_errors(gait_model *gm, gait_data *gd, gait_plant *plant) {
  gait_state s;
  gait_output out;
  test_stand_start(gm, plant, &s);
  s.utime = 5000000;
  CHECK(gait_reset(gm, gd, &s) == GAIT_OK, "reset");
  const double nominal = gait_model_config(gm)->tick_dt;
  int64_t ut = 7000000;  /* the first tick has no previous state: nominal dt, whatever the utime */
  int rc = tick_at(gm, gd, plant, ut, &out);
  CHECK(rc == GAIT_OK && out.dt == nominal, "first tick: rc %d dt %g, expected %g", rc, out.dt, nominal);
  CHECK(out.qp_iter > 0 && out.qp_us > 0, "QP ran: %d iterations, %.1f us", out.qp_iter, out.qp_us);
  rc = tick_at(gm, gd, plant, ut += 2000, &out);
  CHECK(rc == GAIT_OK && out.dt == 0.002, "2 ms later: rc %d dt %g", rc, out.dt);
  rc = tick_at(gm, gd, plant, ut, &out);
  CHECK(rc == GAIT_OK && out.dt == 0, "repeated utime: rc %d dt %g", rc, out.dt);
  rc = tick_at(gm, gd, plant, ut - 1000, &out);
  CHECK(rc == GAIT_E_REJECTED, "utime 1 ms backwards: rc %d (%s), expected GAIT_E_REJECTED", rc, gait_strerror(rc));
  rc = tick_at(gm, gd, plant, INT64_MIN, &out);
  CHECK(rc == GAIT_E_REJECTED, "utime INT64_MIN: rc %d, expected GAIT_E_REJECTED", rc);
  /* the rejected states changed nothing: the next good one is timed from the last accepted */
  rc = tick_at(gm, gd, plant, ut += 1000, &out);
  CHECK(rc == GAIT_OK && out.dt == 0.001, "after the rejects: rc %d dt %g, expected 0.001", rc, out.dt);
  rc = tick_at(gm, gd, plant, ut + 2000000, &out);
  CHECK(rc == GAIT_E_REJECTED, "utime 2 s ahead: rc %d, expected GAIT_E_REJECTED", rc);
  rc = tick_at(gm, gd, plant, INT64_MAX, &out);
  CHECK(rc == GAIT_E_REJECTED, "utime INT64_MAX: rc %d, expected GAIT_E_REJECTED", rc);
  rc = tick_at(gm, gd, plant, ut += 200000, &out);
  CHECK(rc == GAIT_OK && out.dt == 0.05, "200 ms gap: rc %d dt %g, expected the 0.05 s clamp", rc, out.dt);
  /* a reset restarts the clock: an older utime is fine after it */
  gait_plant_state(plant, &s);
  s.utime = 1000;
  CHECK(gait_reset(gm, gd, &s) == GAIT_OK, "second reset");
  rc = tick_at(gm, gd, plant, 1000, &out);
  CHECK(rc == GAIT_OK && out.dt == nominal, "after reset: rc %d dt %g", rc, out.dt);
  rc = tick_at(gm, gd, plant, 2000, &out);
  CHECK(rc == GAIT_OK && out.dt == 0.001, "after reset, 1 ms later: rc %d dt %g", rc, out.dt);
}

int main(void) {
  gait_model *gm;
  gait_data *gd;
  gait_plant *plant;
  int rc = test_controller_setup(&gm, &gd, &plant);
  const gait_config cfg = rc ? (gait_config){0} : *gait_model_config(gm);
  if (rc) return test_report("test_clock");

  clock_errors(gm, gd, plant);

  const double walk_s = 5.0, T = cfg.step_duration;
  walk_result r = run(gm, gd, plant, 2, 2, 0.5, walk_s);
  report("every other state skipped (2 ms, utime honest)", &r);
  CHECK(!r.failed && !r.fell, "walking with skipped states: failed %d fell %d", r.failed, r.fell);
  CHECK(r.bad_dt == 0, "%d ticks with dt other than the 2 ms between states", r.bad_dt);
  CHECK(fabs(r.v_mean - 0.5) < 0.1, "mean velocity %.3f m/s, commanded 0.5", r.v_mean);
  /* cadence and planner rate in real time: a tick-counting clock would give about half of each */
  CHECK(r.steps >= walk_s / T - 2 && r.steps <= walk_s / T + 2, "%d steps in %.0f s (T = %.2f s)", r.steps,
        walk_s, T);
  CHECK(r.planner_steps >= 0.9 * walk_s / cfg.planner_dt && r.planner_steps <= walk_s / cfg.planner_dt + r.steps + 2,
        "%ld planner steps in %.0f s, planner_dt %.3f s", r.planner_steps, walk_s, cfg.planner_dt);
  CHECK(r.allocs == 0, "%ld allocations inside gait_tick", r.allocs);

  /* for comparison only (no check: the outcome of a wrong clock is not a specification): the same
   * run with a utime that counts ticks, as the controller's clock did before */
  r = run(gm, gd, plant, 2, 1, 0.5, walk_s);
  report("for comparison, 2 ms between states but utime +1 ms per tick (tick-counting clock)", &r);

  gait_data_free(gd);
  gait_plant_free(plant);
  gait_model_free(gm);
  return test_report("test_clock");
}
