/* The latent planner's command envelope (gait/latent.h): gait_latent_clamp clamps v^d per axis in the
 * heading frame to the policy's recorded ranges and leaves the height alone; in closed loop the
 * controller counts the planner steps whose command it clamped (gait_output.cmd_clamps), never with
 * ALIP and never for a command inside, and the clamp allocates nothing in the tick. */
#include <math.h>
#include <string.h>
#include "gait/gait.h"
#include "gait/latent.h"
#include "gait/plant.h"
#include "testlib.h"

#define VX (1 << GAIT_CMD_VX)
#define VY (1 << GAIT_CMD_VY)

static void test_clamp(void) {
  gait_latent lp;
  char err[512];
  int rc = gait_latent_init(&lp, 2, 1, err, sizeof err);
  CHECK(rc == GAIT_OK, "latent init: %s", err);
  if (rc) return;
  /* the deployed policy's envelope is the one its header records */
  const gait_cmd_envelope *de = &lp.policy->envelope;
  CHECK(de->known && de->lo[GAIT_CMD_VY] < 0 && de->hi[GAIT_CMD_VY] > 0 && de->lo[GAIT_CMD_VX] < de->hi[GAIT_CMD_VX] &&
            de->source && de->source[0],
        "policy_n2 records an envelope");
  /* a copy of the policy with an envelope of the test's own */
  gait_net pol = *lp.policy;
  pol.envelope = (gait_cmd_envelope){1, {-0.5, -0.2, 0.9}, {1.0, 0.2, 1.05}, "test"};
  lp.policy = &pol;

  double c[GAIT_CMD_AXES] = {0.5, 0.1, 1.0};
  CHECK(gait_latent_clamp(&lp, 0, c) == 0 && c[0] == 0.5 && c[1] == 0.1 && c[2] == 1.0, "inside: untouched");
  double e0[GAIT_CMD_AXES] = {1.0, 0.2, 1.05}, e1[GAIT_CMD_AXES] = {1.0 + 1e-12, -0.2 - 1e-12, 1.0};
  CHECK(gait_latent_clamp(&lp, 0, e0) == 0 && e0[0] == 1.0 && e0[1] == 0.2, "on the bounds: inside");
  CHECK(gait_latent_clamp(&lp, 0, e1) == 0 && e1[0] == 1.0 + 1e-12, "within 1e-9 of them: inside, untouched");

  double a[GAIT_CMD_AXES] = {1.4, 0.1, 1.0};
  CHECK(gait_latent_clamp(&lp, 0, a) == VX, "v_x past its maximum");
  CHECK_NEAR(a[0], 1.0, 1e-15);
  CHECK_NEAR(a[1], 0.1, 1e-15);
  double b[GAIT_CMD_AXES] = {-0.75, -0.3, 1.0};
  CHECK(gait_latent_clamp(&lp, 0, b) == (VX | VY), "both axes below");
  CHECK_NEAR(b[0], -0.5, 1e-15);
  CHECK_NEAR(b[1], -0.2, 1e-15);
  double l[GAIT_CMD_AXES] = {0, 0.3, 1.0};
  CHECK(gait_latent_clamp(&lp, 0, l) == VY, "--lateral 0.3");
  CHECK_NEAR(l[0], 0, 1e-15);
  CHECK_NEAR(l[1], 0.2, 1e-15);
  /* the height is recorded, not clamped */
  double h[GAIT_CMD_AXES] = {0.5, 0, 0.7};
  CHECK(gait_latent_clamp(&lp, 0, h) == 0 && h[2] == 0.7, "height outside: not clamped");

  /* heading frame: at yaw 90 degrees a world v_x of 0.3 is a heading v_y of -0.3, clamped to -0.2 */
  const double yaw = 2 * atan(1.0);  /* 90 degrees */
  double r[GAIT_CMD_AXES] = {0.3, 0, 1.0};
  CHECK(gait_latent_clamp(&lp, yaw, r) == VY, "heading-frame v_y");
  CHECK_NEAR(r[0], 0.2, 1e-12);
  CHECK_NEAR(r[1], 0, 1e-12);
  double w[GAIT_CMD_AXES] = {0, 0.9, 1.0};  /* heading v_x 0.9: inside although world v_y is 0.9 */
  CHECK(gait_latent_clamp(&lp, yaw, w) == 0 && w[1] == 0.9, "heading-frame v_x inside");
  double y3[GAIT_CMD_AXES] = {0, 1.3, 1.0};  /* heading v_x 1.3 -> 1.0: world v_y 1.0 */
  CHECK(gait_latent_clamp(&lp, yaw, y3) == VX, "heading-frame v_x past it");
  CHECK_NEAR(y3[0], 0, 1e-12);
  CHECK_NEAR(y3[1], 1.0, 1e-12);

  /* no envelope, bad arguments: nothing clamped */
  pol.envelope.known = 0;
  double u[GAIT_CMD_AXES] = {3, 3, 1};
  CHECK(gait_latent_clamp(&lp, 0, u) == 0 && u[0] == 3 && u[1] == 3, "no envelope: untouched");
  pol.envelope.known = 1;
  CHECK(gait_latent_clamp(NULL, 0, u) == 0 && gait_latent_clamp(&lp, 0, NULL) == 0 &&
            gait_latent_clamp(&lp, NAN, u) == 0 && u[0] == 3,
        "NULL / NaN yaw");
}

typedef struct {
  long planner_steps, clamps, allocs;
  int fell, failed;
} loop_result;

/* 0.5 s standing, then walk_s at (vx, vy) */
static loop_result walk(gait_planner_kind kind, double vx, double vy, double walk_s) {
  loop_result r;
  memset(&r, 0, sizeof r);
  gait_config cfg;
  gait_config_default(&cfg);
  cfg.planner = kind;
  cfg.latent_n = 2;
  gait_model *gm;
  gait_data *gd;
  gait_plant *plant;
  if (test_controller_setup_cfg(&cfg, &gm, &gd, &plant)) { r.failed = 1; return r; }
  gait_state s;
  gait_output out;
  test_stand_start(gm, plant, &s);
  if (gait_reset(gm, gd, &s)) r.failed = 1;
  gait_command cmd = {GAIT_MODE_STAND, 0, 0, 0, 0};
  const int n_stand = 500, n = n_stand + (int)lround(walk_s * 1000);
  for (int k = 0; k < n && !r.failed; k++) {
    if (k == n_stand) { cmd.mode = GAIT_MODE_WALK; cmd.vx = vx; cmd.vy = vy; }
    gait_plant_state(plant, &s);
    if (k > n_stand + 50) alloc_count_begin();
    int rc = gait_tick(gm, gd, &s, &cmd, &out);
    if (k > n_stand + 50) r.allocs += alloc_count_end();
    if (rc && rc != GAIT_E_QP) { r.failed = 1; break; }
    if (out.planner_ran) r.planner_steps++;
    gait_plant_set_torque(plant, out.tau);
    if (gait_plant_step(plant, 1e-3)) { r.failed = 1; break; }
    if (gait_fall_test(s.qpos, 0.0) != GAIT_UPRIGHT) { r.fell = 1; break; }
  }
  r.clamps = out.cmd_clamps;
  /* a reset starts the count again */
  test_stand_start(gm, plant, &s);
  if (!gait_reset(gm, gd, &s)) {
    gait_command stand = {GAIT_MODE_STAND, 0, 0, 0, 0};
    gait_plant_state(plant, &s);
    if (gait_tick(gm, gd, &s, &stand, &out) == GAIT_OK) CHECK(out.cmd_clamps == 0, "the count after a reset");
  }
  gait_data_free(gd);
  gait_plant_free(plant);
  gait_model_free(gm);
  return r;
}

static void test_counter(void) {
  loop_result a = walk(GAIT_PLANNER_LATENT, 0, 0.3, 1.5);
  CHECK(!a.failed && !a.fell, "latent at v_y 0.3: ran");
  CHECK(a.planner_steps > 50 && a.clamps == a.planner_steps, "latent at v_y 0.3: %ld of %ld planner steps clamped",
        a.clamps, a.planner_steps);
  CHECK(a.allocs == 0, "%ld allocations in the tick", a.allocs);
  loop_result b = walk(GAIT_PLANNER_LATENT, 0, 0.1, 1.5);
  CHECK(!b.failed && b.planner_steps > 50 && b.clamps == 0, "latent at v_y 0.1: %ld clamps", b.clamps);
  loop_result c = walk(GAIT_PLANNER_ALIP, 0, 0.3, 1.5);
  CHECK(!c.failed && c.planner_steps > 50 && c.clamps == 0, "ALIP at v_y 0.3: %ld clamps (ALIP is not clamped)",
        c.clamps);
  printf("test_envelope: latent v_y 0.3: %ld of %ld planner steps clamped; v_y 0.1: %ld; ALIP v_y 0.3: %ld\n",
         a.clamps, a.planner_steps, b.clamps, c.clamps);
}

int main(void) {
  test_clamp();
  test_counter();
  return test_report("test_envelope");
}
