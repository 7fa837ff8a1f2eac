/* Milestones (b) and (c): stepping in place, and walking 5 s at 0.5 m/s under the ALIP planner and
 * the task-space QP in MuJoCo. No fall, no QP fallback, no heap allocation inside gait_tick.
 * And (d): a planner that asks the swing foot to cross over the stance foot gets landings at least
 * gait_config.min_step_y to the swing foot's own side (with the limit off, the same requests cross).
 * And (e): a landing point that jumps at every planner step has its retargets shortened by
 * gait_config.retarget_accel, and the QP needs fewer iterations than without the limit.
 * And (f): turning (gait_command.wz): the torso follows the commanded heading, the feet stay apart in
 * the heading frame, no fallback, no allocation; a yaw rate that is not finite or past the bound is
 * refused with nothing changed. */
#include <math.h>
#include <string.h>
#include <mujoco/mujoco.h>
#include "gait/gait.h"
#include "gait/plant.h"
#include "testlib.h"

typedef struct {
  int fell, failed, steps;
  long fallbacks, allocs, ticks, iters;
  double x_end, y_end, v_mean, tilt_max, zmin, zmax, max_iter;
  double turned, heading_err_max, feet_min;  /* base yaw turned while walking (unwrapped), rad; the largest
                                                |base yaw - gait_output.heading|; smallest feet_dy, m */
} walk_result;

static double wrap(double a) { return atan2(sin(a), cos(a)); }
static double base_yaw(const double *qpos) {
  const double *q = qpos + 3;
  return atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] * q[2] + q[3] * q[3]));
}


/* stand 0.5 s, then walk at vx turning at wz for `walk_s`; v_mean over the last `avg_s` seconds */
static walk_result run(gait_model *gm, gait_data *gd, gait_plant *plant, double vx, double wz, double walk_s,
                       double avg_s) {
  walk_result r;
  memset(&r, 0, sizeof r);
  r.zmin = 1e9;
  r.zmax = -1e9;
  r.feet_min = 1e9;
  double yaw_prev = 0;
  gait_state s;
  gait_output out;
  test_stand_start(gm, plant, &s);
  if (gait_reset(gm, gd, &s)) { r.failed = 1; return r; }
  gait_command cmd = {GAIT_MODE_STAND, 0, 0, 1.0, 0};
  const int n_stand = 500, n = n_stand + (int)lround(walk_s * 1000), n_avg = (int)lround(avg_s * 1000);
  double x_avg0 = 0;
  int stance = -1;
  for (int k = 0; k < n; k++) {
    if (k == n_stand) { cmd.mode = GAIT_MODE_WALK; cmd.vx = vx; cmd.wz = wz; }
    if (k == n - n_avg) x_avg0 = s.qpos[0];
    gait_plant_state(plant, &s);
    if (k > n_stand + 50) alloc_count_begin();
    int rc = gait_tick(gm, gd, &s, &cmd, &out);
    if (k > n_stand + 50) r.allocs += alloc_count_end();
    if (rc && rc != GAIT_E_QP) { r.failed = 1; break; }
    if (out.stance != stance && k > n_stand) r.steps++;
    stance = out.stance;
    r.ticks++;
    r.iters += out.qp_iter;
    r.max_iter = fmax(r.max_iter, out.qp_iter);
    if (k > n_stand) {
      const double yaw = base_yaw(s.qpos);
      if (k > n_stand + 1) r.turned += wrap(yaw - yaw_prev);
      yaw_prev = yaw;
      r.heading_err_max = fmax(r.heading_err_max, fabs(wrap(yaw - out.heading)));
      r.feet_min = fmin(r.feet_min, out.feet_dy);
    }
    gait_plant_set_torque(plant, out.tau);
    if (gait_plant_step(plant, 1e-3)) { r.failed = 1; break; }
    double roll, pitch;
    gait_roll_pitch(s.qpos + 3, &roll, &pitch);
    r.tilt_max = fmax(r.tilt_max, fmax(fabs(roll), fabs(pitch)));
    if (k > n_stand) { r.zmin = fmin(r.zmin, s.qpos[2]); r.zmax = fmax(r.zmax, s.qpos[2]); }
    if (gait_fall_test(s.qpos, 0.0) != GAIT_UPRIGHT) { r.fell = 1; break; }
  }
  r.fallbacks = out.fallbacks;
  r.x_end = s.qpos[0];
  r.y_end = s.qpos[1];
  r.v_mean = (s.qpos[0] - x_avg0) / avg_s;
  return r;
}

static void report(const char *what, const walk_result *r) {
  printf("%s: steps %d, end (%.3f, %.3f) m, mean vx %.3f m/s, height %.3f..%.3f m, tilt max %.3f rad, "
         "QP iterations mean %.1f max %.0f, fallbacks %ld, allocations %ld\n", what, r->steps, r->x_end,
         r->y_end, r->v_mean, r->zmin, r->zmax, r->tilt_max, (double)r->iters / (r->ticks ? r->ticks : 1),
         r->max_iter, r->fallbacks, r->allocs);
}

/* a planner that lands the swing foot 0.2 m to the stance foot's side of the base, across the stance foot */
static int crossing_planner(void *user, const gait_planner_input *in, double a[4]) {
  (void)user;
  a[0] = 0.05;
  a[1] = in->stance == GAIT_LEFT ? 0.2 : -0.2;
  a[2] = a[3] = 0;
  return 0;
}

/* A controller on cfg standing in the stand pose, with planner hook fn driving it: (gm, gd, plant)
 * for hooked_free. Returns GAIT_OK or the first failing status (CHECKed). */
static int hooked_stand(const gait_config *cfg, gait_planner_fn fn, void *user, gait_model **gm,
                        gait_data **gd, gait_plant **plant) {
  int rc = test_controller_setup_cfg(cfg, gm, gd, plant);
  if (rc) return rc;
  double q0[GAIT_NQ];
  gait_state s;
  gait_stand_pose(*gm, q0);
  gait_plant_reset(*plant, q0, NULL);
  gait_plant_state(*plant, &s);
  rc = gait_reset(*gm, *gd, &s);
  CHECK(rc == GAIT_OK, "reset: %s", gait_strerror(rc));
  if (!rc) gait_set_planner_hook(*gd, fn, user);
  return rc;
}

static void hooked_free(gait_model *gm, gait_data *gd, gait_plant *plant) {
  gait_data_free(gd);
  gait_plant_free(plant);
  gait_model_free(gm);
}

/* a planner whose landing point jumps 0.3 m back and forth at every planner step (exploration noise
 * at its worst), about a step at the nominal width */
static int jumping_planner(void *user, const gait_planner_input *in, double a[4]) {
  int *k = user;
  a[0] = (*k)++ % 2 ? 0.2 : -0.1;
  a[1] = in->stance == GAIT_LEFT ? -0.135 : 0.135;
  a[2] = a[3] = 0;
  return 0;
}

/* ticks of ALIP's walk with the jumping planner above from the stand pose, retarget_accel as given;
 * the QP iterations per tick, the retargets shortened, and the steps before a fall */
static double jumping_run(double retarget_accel, int ticks, long *limits, int *steps, int *fell) {
  gait_config cfg;
  gait_config_default(&cfg);
  cfg.planner = GAIT_PLANNER_ALIP;
  cfg.retarget_accel = retarget_accel;
  gait_model *gm = NULL;
  gait_data *gd = NULL;
  gait_plant *plant = NULL;
  int calls = 0, stance = -1;
  int rc = hooked_stand(&cfg, jumping_planner, &calls, &gm, &gd, &plant);
  long iters = 0, n = 0;
  *limits = 0;
  *steps = 0;
  *fell = 0;
  gait_state s;
  gait_output out;
  gait_command cmd = {GAIT_MODE_WALK, 0, 0, 1.0, 0};
  for (int k = 0; !rc && k < ticks; k++) {
    gait_plant_state(plant, &s);
    rc = gait_tick(gm, gd, &s, &cmd, &out);
    if (rc == GAIT_E_QP) rc = GAIT_OK;  /* the fallback's torques are in out */
    if (rc) { *fell = 1; break; }
    iters += out.qp_iter;
    n++;
    if (stance >= 0 && out.stance != stance) (*steps)++;
    stance = out.stance;
    *limits = out.retarget_limits;
    gait_plant_set_torque(plant, out.tau);
    if (gait_plant_step(plant, 1e-3) || gait_fall_test(s.qpos, 0.0) != GAIT_UPRIGHT) { *fell = 1; break; }
  }
  hooked_free(gm, gd, plant);
  return n ? (double)iters / (double)n : 0;
}

/* lateral distance of the left sole centre from the right one, heading frame, at each touchdown of
 * the first `steps` steps (fewer if it falls); returns the smallest and counts the touchdowns */
static double crossing_run(double min_step_y, int steps, int *touchdowns, long *clamps, double *dy_err) {
  char err[600] = "";
  gait_config cfg;
  gait_config_default(&cfg);
  cfg.planner = GAIT_PLANNER_ALIP;
  cfg.min_step_y = min_step_y;
  gait_model *gm = NULL;
  gait_data *gd = NULL;
  gait_plant *plant = NULL;
  mjModel *mm = mj_loadXML(gait_default_model_path(), NULL, err, sizeof err);
  mjData *md = mm ? mj_makeData(mm) : NULL;
  double sep_min = 1e9;
  *touchdowns = 0;
  *clamps = 0;
  *dy_err = 0;
  CHECK(mm && md, "model: %s", err);
  int rc = mm ? hooked_stand(&cfg, crossing_planner, NULL, &gm, &gd, &plant) : 1;
  int sole[2][4];
  for (int f = 0; f < 2 && !rc; f++)
    for (int i = 0; i < 4; i++) {
      char name[32];
      snprintf(name, sizeof name, "%s-sole-%d", f == GAIT_LEFT ? "left" : "right", i);
      sole[f][i] = mj_name2id(mm, mjOBJ_SITE, name);
      CHECK(sole[f][i] >= 0, "no site %s", name);
    }
  gait_state s;
  gait_output out;
  gait_command cmd = {GAIT_MODE_WALK, 0, 0, 1.0, 0};
  int stance = -1;
  for (int k = 0; !rc && k < 4000 && *touchdowns < steps; k++) {
    gait_plant_state(plant, &s);
    rc = gait_tick(gm, gd, &s, &cmd, &out);
    if (rc == GAIT_E_QP) rc = GAIT_OK;
    if (rc) break;
    if (stance >= 0 && out.stance != stance) {  /* a touchdown: both soles are down */
      memcpy(md->qpos, s.qpos, sizeof s.qpos);
      mj_kinematics(mm, md);
      double c[2][3] = {{0}};
      for (int f = 0; f < 2; f++)
        for (int i = 0; i < 4; i++)
          for (int j = 0; j < 3; j++) c[f][j] += 0.25 * md->site_xpos[3 * sole[f][i] + j];
      const double *qb = s.qpos + 3;
      double yaw = atan2(2 * (qb[0] * qb[3] + qb[1] * qb[2]), 1 - 2 * (qb[2] * qb[2] + qb[3] * qb[3]));
      double sep = -sin(yaw) * (c[0][0] - c[1][0]) + cos(yaw) * (c[0][1] - c[1][1]);
      sep_min = fmin(sep_min, sep);
      *dy_err = fmax(*dy_err, fabs(sep - out.feet_dy));  /* the controller's own figure, same state */
      (*touchdowns)++;
    }
    stance = out.stance;
    *clamps = out.target_clamps;
    gait_plant_set_torque(plant, out.tau);
    if (gait_plant_step(plant, 1e-3) || gait_fall_test(s.qpos, 0.0) != GAIT_UPRIGHT) break;
  }
  hooked_free(gm, gd, plant);
  mj_deleteData(md);
  mj_deleteModel(mm);
  return sep_min;
}

int main(void) {
  gait_model *gm;
  gait_data *gd;
  gait_plant *plant;
  int rc = test_controller_setup(&gm, &gd, &plant);
  const gait_config cfg = rc ? (gait_config){0} : *gait_model_config(gm);
  if (rc) return test_report("test_walk");

  /* (b) stepping in place: 3 s */
  walk_result r = run(gm, gd, plant, 0.0, 0.0, 3.0, 2.0);
  report("stepping in place", &r);
  CHECK(!r.failed && !r.fell, "stepping in place: failed %d fell %d", r.failed, r.fell);
  CHECK(r.steps >= 3.0 / cfg.step_duration - 1, "only %d steps in 3 s", r.steps);
  CHECK(hypot(r.x_end, r.y_end) < 0.2, "stepping in place drifted to (%.3f, %.3f)", r.x_end, r.y_end);
  CHECK(fabs(r.v_mean) < 0.1, "stepping in place moved at %.3f m/s", r.v_mean);
  CHECK(r.fallbacks == 0, "%ld QP fallbacks", r.fallbacks);
  CHECK(r.allocs == 0, "%ld allocations inside gait_tick", r.allocs);

  /* (c) walking 5 s at 0.5 m/s; mean velocity over the last 2 s */
  r = run(gm, gd, plant, 0.5, 0.0, 5.0, 2.0);
  report("walking 0.5 m/s", &r);
  CHECK(!r.failed && !r.fell, "walking: failed %d fell %d", r.failed, r.fell);
  CHECK(fabs(r.v_mean - 0.5) < 0.1, "mean velocity %.3f m/s, commanded 0.5", r.v_mean);
  CHECK(fabs(r.y_end) < 0.3, "walked sideways to y = %.3f", r.y_end);
  CHECK(r.zmin > 0.95 && r.zmax < 1.05, "base height %.3f..%.3f", r.zmin, r.zmax);
  CHECK(r.tilt_max < 0.15, "torso tilt %.3f rad", r.tilt_max);
  CHECK(r.fallbacks == 0, "%ld QP fallbacks", r.fallbacks);
  CHECK(r.allocs == 0, "%ld allocations inside gait_tick", r.allocs);
  CHECK(fabs(r.turned) < 0.05 && r.heading_err_max < 0.05, "without wz the heading moved: turned %.3f rad, "
        "heading error %.3f rad", r.turned, r.heading_err_max);

  /* (f) turning: in place at 0.5 rad/s, and walking 0.3 m/s at -0.5 rad/s (a 0.6 m radius), 4 s each */
  const double turns[2][2] = {{0.0, 0.5}, {0.3, -0.5}};
  for (int i = 0; i < 2; i++) {
    const double walk_s = 4.0;
    r = run(gm, gd, plant, turns[i][0], turns[i][1], walk_s, 2.0);
    char what[64];
    snprintf(what, sizeof what, "turning v %.1f wz %+.1f", turns[i][0], turns[i][1]);
    report(what, &r);
    printf("  turned %.3f rad (commanded %.3f), heading error max %.3f rad, feet_dy min %.3f m\n", r.turned,
           turns[i][1] * walk_s, r.heading_err_max, r.feet_min);
    CHECK(!r.failed && !r.fell, "%s: failed %d fell %d", what, r.failed, r.fell);
    CHECK(fabs(r.turned - turns[i][1] * walk_s) < 0.1, "%s: turned %.3f rad, commanded %.3f", what, r.turned,
          turns[i][1] * walk_s);
    CHECK(r.heading_err_max < 0.05, "%s: the base yaw left the commanded heading by %.3f rad", what, r.heading_err_max);
    CHECK(r.feet_min > 0.1, "%s: the feet came %.3f m apart in the heading frame", what, r.feet_min);
    CHECK(r.fallbacks == 0 && r.allocs == 0, "%s: %ld fallbacks, %ld allocations", what, r.fallbacks, r.allocs);
  }
  {
    gait_state s;
    gait_output out;
    memset(&out, 0x5a, sizeof out);
    const gait_output keep = out;
    gait_plant_state(plant, &s);
    s.utime += 1000;
    const double bad[4] = {NAN, INFINITY, GAIT_YAW_RATE_MAX + 1e-9, -1.5};
    const int want[4] = {GAIT_E_NONFINITE, GAIT_E_NONFINITE, GAIT_E_INVAL, GAIT_E_INVAL};
    for (int i = 0; i < 4; i++) {
      const gait_command c = {GAIT_MODE_WALK, 0.2, 0, 0, bad[i]};
      rc = gait_tick(gm, gd, &s, &c, &out);
      CHECK(rc == want[i] && !memcmp(&out, &keep, sizeof out), "wz %g: status %d (%s), output %s", bad[i], rc,
            gait_strerror(rc), memcmp(&out, &keep, sizeof out) ? "written" : "untouched");
    }
    const gait_command ok = {GAIT_MODE_WALK, 0.2, 0, 0, -GAIT_YAW_RATE_MAX};
    rc = gait_tick(gm, gd, &s, &ok, &out);
    CHECK(gait_tick_has_torque(rc), "wz at the bound refused: %s", gait_strerror(rc));
  }

  gait_data_free(gd);
  gait_plant_free(plant);
  gait_model_free(gm);

  /* (d) the feet never cross, whatever the planner asks */
  int td, td0;
  long cl, cl0;
  double dy_err, dy_err0;
  double sep = crossing_run(cfg.min_step_y, 3, &td, &cl, &dy_err);
  double sep0 = crossing_run(-1.0, 3, &td0, &cl0, &dy_err0);
  printf("crossing planner: sole separation at touchdown min %.3f m over %d touchdowns, %ld targets clamped "
         "(min_step_y %.2f); with min_step_y -1 %.3f m over %d touchdowns, %ld clamped\n",
         sep, td, cl, cfg.min_step_y, sep0, td0, cl0);
  CHECK(cfg.min_step_y >= 0.1, "default min_step_y %.3f m: the 0.08 m wide soles could touch", cfg.min_step_y);
  CHECK(td >= 3 && cl > 0, "%d touchdowns, %ld clamps", td, cl);
  CHECK(sep > cfg.min_step_y - 0.03, "the feet landed %.3f m apart, min_step_y %.3f", sep, cfg.min_step_y);
  CHECK(td0 >= 1 && sep0 < 0.05, "without the limit the request landed %.3f m apart (%d touchdowns): "
        "the planner does not ask for crossing", sep0, td0);
  CHECK(cl0 == 0, "%ld clamps with min_step_y -1", cl0);
  CHECK(dy_err < 1e-9 && dy_err0 < 1e-9, "gait_output.feet_dy differs from the soles' sites by %.3g / %.3g m",
        dy_err, dy_err0);
  {
    gait_config bad;
    gait_config_default(&bad);
    bad.min_step_y = 1.5;
    gait_model *bm = NULL;
    CHECK(gait_model_load(&bad, &bm, NULL, 0) == GAIT_E_INVAL && !bm, "min_step_y 1.5 m accepted");
    gait_config_default(&bad);
    bad.retarget_accel = -1;
    CHECK(gait_model_load(&bad, &bm, NULL, 0) == GAIT_E_INVAL && !bm, "retarget_accel -1 accepted");
  }

  /* (e) a landing point that jumps at every planner step: the limit shortens the retargets, and the
   * QP then needs fewer iterations than with the limit off */
  {
    long lim, lim0;
    int st, st0, fell, fell0;
    const int ticks = 2500;
    double it = jumping_run(cfg.retarget_accel, ticks, &lim, &st, &fell);
    double it0 = jumping_run(0, ticks, &lim0, &st0, &fell0);
    printf("jumping planner, %d ticks: retarget_accel %.0f m/s^2: %.1f QP iterations per tick, %ld retargets "
           "limited, %d steps%s; no limit: %.1f per tick, %ld limited, %d steps%s\n", ticks, cfg.retarget_accel,
           it, lim, st, fell ? ", fell" : "", it0, lim0, st0, fell0 ? ", fell" : "");
    CHECK(cfg.retarget_accel > 0 && lim > 0 && lim0 == 0, "retargets limited: %ld with the limit, %ld without",
          lim, lim0);
    CHECK(!fell && st >= 4, "with the limit the jumping planner's walk fell or stalled (%d steps)", st);
    CHECK(it < 0.8 * it0, "QP iterations per tick %.1f with the limit, %.1f without", it, it0);
  }
  return test_report("test_walk");
}
