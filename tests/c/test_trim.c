/* The latent planner's speed trim (gait_config.speed_trim_rate): an integral on the walked speed's error
 * that raises the forward command the policy sees. Under a steady force on the base, which the policy alone
 * walks off its command, the trimmed controller walks the command. The trim is bounded; it holds while the
 * command ramps and for speed_trim_settle after, and at heights the policy was not trained at; the policy's envelope holds it; it is zero for
 * ALIP, while standing and after a reset; it allocates nothing in the tick; bad settings are refused. */
#include <math.h>
#include <string.h>
#include "gait/gait.h"
#include "gait/plant.h"
#include "testlib.h"

typedef struct {
  double v_end;           /* mean base v_x over the last 3 s, m/s */
  double trim_end;        /* the trim at the end */
  double trim_absmax;     /* largest |trim| over the run */
  double trim_ramp0, trim_ramp1;  /* the trim 0.5 s into the ramp and at its end */
  double trim_after[2];   /* the trim 0.6 s after the ramp's end, and 0.05 s before the settle time is up,
                          * counted from when the ramping command came within GAIT_SPEED_TRIM_STEADY of
                          * its end value, the earliest the settle time can start */
  double trim_stand;      /* largest |trim| after the walk stopped (standing) */
  long allocs;
  int fell, failed;
} trim_run;

/* 0.5 s standing, then walk at base height z (0: the default): vx until ramp_at, a ramp to vx2 over ramp_s
 * (ramp_s 0: none), for walk_s in all, with a force fx on the base from 1.5 s of walking; then 1 s of
 * standing. settle: cfg.speed_trim_settle (< 0: the default). */
static trim_run walk(gait_planner_kind kind, double rate, double vx, double vx2, double ramp_at, double ramp_s,
                     double fx, double walk_s, double z, double settle) {
  trim_run r;
  memset(&r, 0, sizeof r);
  gait_config cfg;
  gait_config_default(&cfg);
  cfg.planner = kind;
  cfg.latent_n = 2;
  cfg.speed_trim_rate = rate;
  if (settle >= 0) cfg.speed_trim_settle = settle;
  const double t_settle = cfg.speed_trim_settle;
  /* the ramp's command is within the trim's steady band of vx2 from here on */
  const double t_band = ramp_s > 0 ? ramp_at + ramp_s * (1 - fmin(1, GAIT_SPEED_TRIM_STEADY / fabs(vx2 - vx))) : 0;
  gait_model *gm;
  gait_data *gd;
  gait_plant *plant;
  if (test_controller_setup_cfg(&cfg, &gm, &gd, &plant)) { r.failed = 1; return r; }
  gait_state s;
  gait_output out;
  memset(&out, 0, sizeof out);
  test_stand_start(gm, plant, &s);
  if (gait_reset(gm, gd, &s)) r.failed = 1;
  gait_command cmd = {GAIT_MODE_STAND, 0, 0, 0, 0};
  const int n_stand = 500, n_walk = (int)lround(walk_s * 1000), n_end = n_stand + n_walk + 1000;
  const int k_avg = n_stand + n_walk - 3000;
  double x_avg = 0;
  for (int k = 0; k < n_end && !r.failed; k++) {
    const double tw = (k - n_stand) * 1e-3;  /* time walking */
    if (k >= n_stand && k < n_stand + n_walk) {
      cmd.mode = GAIT_MODE_WALK;
      cmd.height = z;
      double f = ramp_s > 0 ? (tw - ramp_at) / ramp_s : 0;
      f = f < 0 ? 0 : (f > 1 ? 1 : f);
      cmd.vx = vx + f * (vx2 - vx);
      gait_plant_set_push(plant, tw >= 1.5 ? fx : 0, 0, 0);
    } else if (k >= n_stand) {
      cmd.mode = GAIT_MODE_STAND;
      cmd.vx = 0;
      gait_plant_set_push(plant, 0, 0, 0);
    }
    gait_plant_state(plant, &s);
    if (k == k_avg) x_avg = s.qpos[0];
    if (k == n_stand + n_walk) r.v_end = (s.qpos[0] - x_avg) / 3.0;
    const int counted = k > n_stand + 50;
    if (counted) alloc_count_begin();
    int rc = gait_tick(gm, gd, &s, &cmd, &out);
    if (counted) r.allocs += alloc_count_end();
    if (rc && rc != GAIT_E_QP) { r.failed = 1; break; }
    r.trim_absmax = fmax(r.trim_absmax, fabs(out.speed_trim));
    if (ramp_s > 0 && k == n_stand + (int)lround((ramp_at + 0.5) * 1000)) r.trim_ramp0 = out.speed_trim;
    if (ramp_s > 0 && k == n_stand + (int)lround((ramp_at + ramp_s) * 1000)) r.trim_ramp1 = out.speed_trim;
    if (ramp_s > 0 && k == n_stand + (int)lround((ramp_at + ramp_s + 0.6) * 1000)) r.trim_after[0] = out.speed_trim;
    if (ramp_s > 0 && k == n_stand + (int)lround((t_band + t_settle - 0.05) * 1000)) r.trim_after[1] = out.speed_trim;
    if (k == n_stand + n_walk - 1) r.trim_end = out.speed_trim;
    if (k > n_stand + n_walk + 500)  /* the last step has landed: standing */
      r.trim_stand = fmax(r.trim_stand, fabs(out.speed_trim));
    gait_plant_set_torque(plant, out.tau);
    if (gait_plant_step(plant, 1e-3)) { r.failed = 1; break; }
    if (gait_fall_test(s.qpos, 0.0) != GAIT_UPRIGHT) { r.fell = 1; break; }
  }
  /* a reset clears it: the first tick after one reports no trim */
  test_stand_start(gm, plant, &s);
  if (!r.failed && !gait_reset(gm, gd, &s)) {
    gait_command stand = {GAIT_MODE_STAND, 0, 0, 0, 0};
    if (gait_tick(gm, gd, &s, &stand, &out) == GAIT_OK)
      CHECK(out.speed_trim == 0, "the trim after a reset");
  }
  gait_data_free(gd);
  gait_plant_free(plant);
  gait_model_free(gm);
  return r;
}

static void test_config(void) {
  struct { double rate, max, err_max, settle; } bad[] = {
      {-0.1, 0.4, 0.1, 2}, {10.5, 0.4, 0.1, 2}, {NAN, 0.4, 0.1, 2}, {0.5, -0.1, 0.1, 2}, {0.5, 1.5, 0.1, 2},
      {0.5, 0.4, 0, 2},    {0.5, 0.4, 1.5, 2},  {0.5, 0.4, 0.1, -1}, {0.5, 0.4, 0.1, 31}, {0.5, 0.4, 0.1, NAN}};
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    gait_config cfg;
    gait_config_default(&cfg);
    cfg.speed_trim_rate = bad[i].rate;
    cfg.speed_trim_max = bad[i].max;
    cfg.speed_trim_err_max = bad[i].err_max;
    cfg.speed_trim_settle = bad[i].settle;
    gait_model *gm = NULL;
    char err[512] = "";
    int rc = gait_model_load(&cfg, &gm, err, sizeof err);
    CHECK(rc == GAIT_E_INVAL && strstr(err, "speed_trim"), "rate %g max %g err_max %g settle %g: rc %d (%s)",
          bad[i].rate, bad[i].max, bad[i].err_max, bad[i].settle, rc, err);
    gait_model_free(gm);
  }
  gait_config cfg;
  gait_config_default(&cfg);
  CHECK(cfg.speed_trim_rate > 0 && cfg.speed_trim_max > 0 && cfg.speed_trim_settle > 0.6, "on by default");
}

static void test_force(void) {
  const double tmax = 0.4;
  /* steady pushes along the walk and against it: the policy alone walks off the command, trimmed it walks it */
  const double cases[][2] = {{0.5, 20}, {-0.5, -20}, {-0.5, 10}};
  for (int i = 0; i < 3; i++) {
    const double v = cases[i][0], f = cases[i][1];
    trim_run on = walk(GAIT_PLANNER_LATENT, 0.5, v, v, 0, 0, f, 14, 0, -1);
    trim_run off = walk(GAIT_PLANNER_LATENT, 0, v, v, 0, 0, f, 14, 0, -1);
    CHECK(!on.failed && !on.fell && !off.failed && !off.fell, "%+g N at %+.2f: walked", f, v);
    CHECK(fabs(off.v_end - v) > 0.08, "%+g N, no trim: walks %.3f at %+.2f (the disturbance is felt)", f,
          off.v_end, v);
    CHECK(fabs(on.v_end - v) < 0.04, "%+g N, trimmed: walks %.3f at %+.2f", f, on.v_end, v);
    CHECK(f > 0 ? on.trim_end < -0.05 : on.trim_end > 0.05, "%+g N: trim %.3f against the force", f,
          on.trim_end);
    CHECK(on.trim_absmax <= tmax + 1e-12 && off.trim_absmax == 0, "bounded: %.3f, off: %.3f", on.trim_absmax,
          off.trim_absmax);
    CHECK(on.trim_stand == 0, "standing after the walk: trim %.3g", on.trim_stand);
    CHECK(on.allocs == 0, "%ld allocations in the tick", on.allocs);
    printf("test_trim: %+g N at %+.2f m/s: trimmed %.3f (trim %+.3f), policy alone %.3f\n", f, v, on.v_end,
           on.trim_end, off.v_end);
  }
  trim_run alip = walk(GAIT_PLANNER_ALIP, 0.5, 0.5, 0.5, 0, 0, 20, 6, 0, -1);
  CHECK(!alip.failed && !alip.fell && alip.trim_absmax == 0, "ALIP: no trim (%.3g)", alip.trim_absmax);
}

static void test_ramp(void) {
  /* a trim learnt at 0.4 m/s under a push holds through a ramp to 0.8 and for the settle time after it (its
   * lag is no steady error), then learns again */
  trim_run r = walk(GAIT_PLANNER_LATENT, 0.5, 0.4, 0.8, 6, 2.0, 20, 12, 0, -1);
  CHECK(!r.failed && !r.fell, "ramp: walked");
  CHECK(fabs(r.trim_ramp0) > 0.05, "a trim before the ramp: %.3f", r.trim_ramp0);
  CHECK(r.trim_ramp1 == r.trim_ramp0, "the trim holds while the command ramps: %.6f -> %.6f", r.trim_ramp0,
        r.trim_ramp1);
  CHECK(r.trim_after[0] == r.trim_ramp1 && r.trim_after[1] == r.trim_ramp1,
        "and for the settle time after: %.6f, %.6f", r.trim_after[0], r.trim_after[1]);
  CHECK(r.trim_end != r.trim_ramp1, "then it learns: %.6f -> %.6f", r.trim_ramp1, r.trim_end);
  /* with no settle time it learns once vbar's step holds the ramp's end */
  trim_run q = walk(GAIT_PLANNER_LATENT, 0.5, 0.4, 0.8, 6, 2.0, 20, 9, 0, 0);
  CHECK(!q.failed && !q.fell && q.trim_ramp1 == q.trim_ramp0 && q.trim_after[0] != q.trim_ramp1,
        "settle 0: holds in the ramp (%.6f -> %.6f), learns 0.6 s after (%.6f)", q.trim_ramp0, q.trim_ramp1,
        q.trim_after[0]);
  printf("test_trim: ramp 0.4 -> 0.8 m/s: trim %+.3f held to the settle time, %+.3f at the end\n", r.trim_ramp1,
         r.trim_end);
}

static void test_envelope(void) {
  /* just inside the envelope's top with a push backward: the trim stops where the command meets it */
  gait_latent lp;
  char err[256];
  if (gait_latent_init(&lp, 2, 1, err, sizeof err) || !lp.policy->envelope.known) {
    CHECK(0, "policy_n2 with an envelope: %s", err);
    return;
  }
  const double hi = lp.policy->envelope.hi[GAIT_CMD_VX], v = hi - 0.1;
  trim_run r = walk(GAIT_PLANNER_LATENT, 0.5, v, v, 0, 0, -10, 8, 0, -1);
  CHECK(!r.failed && !r.fell, "at %.2f m/s: walked", v);
  CHECK(r.v_end < v - 0.05, "walks %.3f at %.2f: short, so the trim would go on", r.v_end, v);
  CHECK(r.trim_end <= hi - v + 0.02, "trim %.3f held by the envelope (%.2f above the command)", r.trim_end,
        hi - v);
  printf("test_trim: %.2f m/s, -10 N: walks %.3f, trim %+.3f (envelope %.2f)\n", v, r.v_end, r.trim_end, hi);
}

static void test_height(void) {
  /* at a height the policy was not trained at (policy_n2: 1.0 m only) the trim does not learn */
  trim_run r = walk(GAIT_PLANNER_LATENT, 0.5, 0.5, 0.5, 0, 0, 20, 6, 0.95, -1);
  CHECK(!r.failed && !r.fell && r.trim_absmax == 0, "at 0.95 m: trim %.3g", r.trim_absmax);
}

int main(void) {
  test_config();
  test_force();
  test_ramp();
  test_envelope();
  test_height();
  return test_report("test_trim");
}
