/* The LCM controller loop's handlers, in-process (no network): answers, every reject kind,
 * damping latches and how they end, status contents, and no allocation per message. */
#include <stdint.h>
#include <math.h>
#include <string.h>
#include "testlib.h"
#include "lcm_loop.h"

typedef struct {
  int n_motor, n_status, n_other;
  uint8_t motor[4096], status[4096];
  int motor_len, status_len;
} recorder;

static int rec_publish(void *user, const char *ch, const void *buf, int len) {
  recorder *r = user;
  if (!strcmp(ch, "GAIT_MOTOR")) { memcpy(r->motor, buf, (size_t)len); r->motor_len = len; r->n_motor++; }
  else if (!strcmp(ch, "GAIT_STATUS")) { memcpy(r->status, buf, (size_t)len); r->status_len = len; r->n_status++; }
  else r->n_other++;
  return 0;
}

static uint8_t buf[4096];
static libgait_state_t st;

static int enc_state(void) { return libgait_state_t_encode(buf, 0, sizeof buf, &st); }

static libgait_motor_command_t last_motor(const recorder *r) {
  libgait_motor_command_t mc;
  memset(&mc, 0, sizeof mc);
  int n = libgait_motor_command_t_decode(r->motor, 0, r->motor_len, &mc);
  CHECK(n == r->motor_len, "motor command decodes (%d of %d bytes)", n, r->motor_len);
  return mc;
}

/* Forces a status out and decodes it (decoding strings allocates: outside the counted parts). */
static void check_status(lcm_loop *L, recorder *r, double now, const char *want_names, int want_damping,
                         const char *want_reason) {
  L->next_status_time = now;
  lcm_loop_poll(L, now);
  libgait_status_t s;
  int n = libgait_status_t_decode(r->status, 0, r->status_len, &s);
  CHECK(n == r->status_len, "status decodes");
  if (n != r->status_len) return;
  CHECK(!strcmp(s.fault_names, want_names), "fault_names '%s', expected '%s'", s.fault_names, want_names);
  CHECK(s.damping == want_damping, "damping %d, expected %d", s.damping, want_damping);
  CHECK(!strcmp(s.damping_reason, want_reason), "damping_reason '%s', expected '%s'", s.damping_reason, want_reason);
  CHECK(s.states_received == L->states_received && s.states_accepted == L->states_accepted, "state counts");
  libgait_status_t_decode_cleanup(&s);
}

static int damping_cmd(const libgait_motor_command_t *mc) {
  double kd = 0, rest = 0;
  for (int i = 0; i < GAIT_NU; i++) { kd += mc->kd[i]; rest += fabs(mc->tau[i]) + fabs(mc->kp[i]); }
  return kd > 0 && rest == 0;
}

/* A fresh loop with the default options (50 ms hold), fed a few good states. */
static void fresh_loop(lcm_loop *L, const gait_model *gm, gait_data *gd, const lcm_limits *lim, recorder *rec,
                       const gait_state *gs, double *now, int64_t *ut) {
  lcm_loop_opts o;
  lcm_loop_opts_default(&o);
  memset(rec, 0, sizeof *rec);
  CHECK(lcm_loop_init(L, gm, gd, lim, &o, rec_publish, rec) == GAIT_OK, "init with defaults");
  lcm_state_from_gait(gs, &st);
  for (int k = 0; k < 5; k++) {
    st.utime = *ut += 1000;
    *now += 0.001;
    lcm_loop_on_state(L, buf, enc_state(), *now, *now);
  }
}

/* Absurd but finite states, the utime extremes, the jump between states: each counted as its
 * kind, never answered (so never with a saturating torque), and the next good state is. */
static void test_plausibility(const gait_model *gm, gait_data *gd, const lcm_limits *lim, const gait_state *gs) {
  static lcm_loop L;
  static recorder rec;
  double now = 200;
  int64_t ut = 1000000;
  fresh_loop(&L, gm, gd, lim, &rec, gs, &now, &ut);
  CHECK(rec.n_motor == 5, "5 good states answered (%d)", rec.n_motor);
  int jr = -1;  /* a limited joint with room to move 0.3 rad inside its range */
  for (int j = 0; j < GAIT_NJ && jr < 0; j++)
    if (lim->limited[j] && lim->hi[j] - gs->qpos[7 + j] > 0.3) jr = j;
  CHECK(jr >= 0, "a joint to move");
  struct { const char *what; int kind; const char *msg; } cases[] = {
    {"base velocity 1e6", LIBGAIT_STATUS_T_FAULT_BASE_VELOCITY, "base speed"},
    {"base velocity 11 m/s", LIBGAIT_STATUS_T_FAULT_BASE_VELOCITY, "base speed"},
    {"angular rate 1e3", LIBGAIT_STATUS_T_FAULT_ANGULAR_RATE, "angular rate"},
    {"joint rate 500", LIBGAIT_STATUS_T_FAULT_JOINT_VELOCITY, "rate"},
    {"base x 1e300", LIBGAIT_STATUS_T_FAULT_POSITION, "base at"},
    {"base z 50", LIBGAIT_STATUS_T_FAULT_POSITION, "base at"},
    {"base z jumps 0.3 m", LIBGAIT_STATUS_T_FAULT_STATE_JUMP, "base moved"},
    {"joint jumps 0.3 rad", LIBGAIT_STATUS_T_FAULT_STATE_JUMP, "moved"},
    {"base turns 0.5 rad", LIBGAIT_STATUS_T_FAULT_STATE_JUMP, "base turned"},
    {"utime INT64_MIN", LIBGAIT_STATUS_T_FAULT_UTIME, "not after"},
    {"utime -1", LIBGAIT_STATUS_T_FAULT_UTIME, "not after"},
    {"utime INT64_MAX", LIBGAIT_STATUS_T_FAULT_UTIME, "jumps"},
  };
  for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
    libgait_state_t good = st;
    int64_t before = L.fault_count[cases[c].kind];
    int nm = rec.n_motor;
    st.utime = ut + 1000;
    switch (c) {
      case 0: st.qvel[0] = 1e6; break;
      case 1: st.qvel[1] = 11; break;
      case 2: st.qvel[4] = 1e3; break;
      case 3: st.qvel[6 + jr] = 500; break;
      case 4: st.qpos[0] = 1e300; break;
      case 5: st.qpos[2] = 50; break;
      case 6: st.qpos[2] += 0.3; break;
      case 7: st.qpos[7 + jr] += 0.3; break;
      case 8: { double a = 0.25; double w = st.qpos[3], z = st.qpos[6];  /* turn 0.5 rad about z */
                st.qpos[3] = w * cos(a) - z * sin(a); st.qpos[6] = z * cos(a) + w * sin(a);
                st.qpos[4] = good.qpos[4] * cos(a) + good.qpos[5] * sin(a); st.qpos[5] = good.qpos[5] * cos(a) - good.qpos[4] * sin(a);
                break; }
      case 9: st.utime = INT64_MIN; break;
      case 10: st.utime = -1; break;
      case 11: st.utime = INT64_MAX; break;
    }
    now += 0.001;
    lcm_loop_on_state(&L, buf, enc_state(), now, now);
    CHECK(L.fault_count[cases[c].kind] == before + 1, "%s counted as %s", cases[c].what, lcm_loop_fault_name(cases[c].kind));
    CHECK(strstr(L.last_fault, cases[c].msg) != NULL, "%s: message '%s'", cases[c].what, L.last_fault);
    CHECK(rec.n_motor == nm, "%s not answered", cases[c].what);
    st = good;
    st.utime = ut += 1000;
    now += 0.001;
    lcm_loop_on_state(&L, buf, enc_state(), now, now);
    CHECK(rec.n_motor == nm + 1 && last_motor(&rec).state_utime == ut, "good state after %s answered", cases[c].what);
  }
  CHECK(!L.damping, "isolated implausible states latch nothing");
  /* a first state is checked against nothing before it: utime INT64_MIN is refused as negative */
  static lcm_loop L2;
  static recorder rec2;
  lcm_loop_opts o;
  lcm_loop_opts_default(&o);
  lcm_loop_init(&L2, gm, gd, lim, &o, rec_publish, &rec2);
  st.utime = INT64_MIN;
  lcm_loop_on_state(&L2, buf, enc_state(), now, now);
  CHECK(L2.fault_count[LIBGAIT_STATUS_T_FAULT_UTIME] == 1 && strstr(L2.last_fault, "negative"), "first state at INT64_MIN: %s",
        L2.last_fault);
  CHECK(rec2.n_motor == 0, "not answered");
  /* gaps: a robot period lost is counted as missing */
  int64_t miss = L.states_missing;
  st.utime = ut += 4000;  /* three periods lost */
  now += 0.004;
  lcm_loop_on_state(&L, buf, enc_state(), now, now);
  CHECK(L.states_missing == miss + 3, "3 missing states counted (%lld)", (long long)(L.states_missing - miss));
}

/* The start command is checked by the command check; values the bus refuses refuse the start. */
static void test_command_check(const gait_model *gm, gait_data *gd, const lcm_limits *lim) {
  char why[160];
  struct { int mode; double vx, vy, h, wz; int ok; } c[] = {
    {LIBGAIT_COMMAND_T_MODE_WALK, 0.5, 0, 0, 0, 1}, {LIBGAIT_COMMAND_T_MODE_WALK, 1e308, 0, 0, 0, 0},
    {LIBGAIT_COMMAND_T_MODE_WALK, 0, -1e300, 0, 0, 0}, {LIBGAIT_COMMAND_T_MODE_STAND, 0, 0, 99, 0, 0},
    {LIBGAIT_COMMAND_T_MODE_STAND, 0, 0, 1.0, 0, 1}, {LIBGAIT_COMMAND_T_MODE_STAND, 0, 0, 0.1, 0, 0},
    {LIBGAIT_COMMAND_T_MODE_STAND, 0, 0, -5, 0, 1}, {LIBGAIT_COMMAND_T_MODE_WALK, NAN, 0, 0, 0, 0}, {9, 0, 0, 0, 0, 0},
    {LIBGAIT_COMMAND_T_MODE_WALK, 0.5, 0, 0, 0.25, 1}, {LIBGAIT_COMMAND_T_MODE_WALK, 0, 0, 0, -GAIT_YAW_RATE_MAX, 1},
    {LIBGAIT_COMMAND_T_MODE_WALK, 0, 0, 0, 1.0001, 0}, {LIBGAIT_COMMAND_T_MODE_WALK, 0, 0, 0, NAN, 0},
    {LIBGAIT_COMMAND_T_MODE_WALK, 0, 0, 0, -INFINITY, 0},
  };
  static lcm_loop L;
  for (size_t i = 0; i < sizeof c / sizeof c[0]; i++) {
    int r = lcm_loop_check_command(c[i].mode, c[i].vx, c[i].vy, c[i].h, c[i].wz, why, sizeof why);
    CHECK((r == 0) == c[i].ok, "command %zu (mode %d v %g %g h %g wz %g): %s", i, c[i].mode, c[i].vx, c[i].vy, c[i].h,
          c[i].wz, r ? why : "ok");
    lcm_loop_opts o;
    lcm_loop_opts_default(&o);
    o.start.mode = (gait_mode)c[i].mode;
    o.start.vx = c[i].vx;
    o.start.vy = c[i].vy;
    o.start.height = c[i].h;
    o.start.wz = c[i].wz;
    int ri = lcm_loop_init(&L, gm, gd, lim, &o, rec_publish, NULL);
    CHECK((ri == GAIT_OK) == c[i].ok, "start %zu: init %d", i, ri);
  }
}

/* command_t.yaw_rate reaches the controller's command; one that is not finite or past the bound is a
 * counted command fault that leaves the command in force as it was. */
static void test_yaw_rate_command(const gait_model *gm, gait_data *gd, const lcm_limits *lim, const gait_state *gs) {
  static lcm_loop L;
  static recorder rec;
  double now = 200;
  int64_t ut = 1000000;
  fresh_loop(&L, gm, gd, lim, &rec, gs, &now, &ut);
  libgait_command_t cmd = {0};
  cmd.mode = LIBGAIT_COMMAND_T_MODE_WALK;
  cmd.v_x = 0.3;
  cmd.yaw_rate = 0.5;
  lcm_loop_on_command(&L, buf, libgait_command_t_encode(buf, 0, sizeof buf, &cmd), now);
  CHECK(L.cmd.mode == GAIT_MODE_WALK && L.cmd.vx == 0.3 && L.cmd.wz == 0.5, "yaw_rate 0.5 taken (wz %g)", L.cmd.wz);
  const double bad[] = {NAN, INFINITY, 1.5, -2};
  for (int i = 0; i < 4; i++) {
    const int64_t n0 = L.fault_count[LIBGAIT_STATUS_T_FAULT_COMMAND];
    cmd.yaw_rate = bad[i];
    cmd.v_x = 0.1;
    lcm_loop_on_command(&L, buf, libgait_command_t_encode(buf, 0, sizeof buf, &cmd), now);
    CHECK(L.fault_count[LIBGAIT_STATUS_T_FAULT_COMMAND] == n0 + 1, "yaw_rate %g counted as a command fault", bad[i]);
    CHECK(L.cmd.vx == 0.3 && L.cmd.wz == 0.5 && !L.damping, "yaw_rate %g changed the command", bad[i]);
    CHECK(strstr(L.last_fault, "yaw_rate") != NULL, "the fault names yaw_rate: %s", L.last_fault);
  }
  /* the turning command ticks */
  st.utime = ut += 1000;
  now += 0.001;
  lcm_loop_on_state(&L, buf, enc_state(), now, now);
  CHECK(last_motor(&rec).mode == LIBGAIT_COMMAND_T_MODE_WALK && last_motor(&rec).state_utime == ut, "turning command answered");
}

/* Operator DAMP and STOP answer with motor damping (kd > 0), STAND resumes; silence damps on a
 * steady schedule; a gap shorter than the hold window is ticked normally; late answers count. */
static void test_damping(const gait_model *gm, gait_data *gd, const lcm_limits *lim, const gait_state *gs) {
  static lcm_loop L;
  static recorder rec;
  double now = 300;
  int64_t ut = 1000000;
  fresh_loop(&L, gm, gd, lim, &rec, gs, &now, &ut);
  libgait_command_t cmd = {0};
  int modes[2] = {LIBGAIT_COMMAND_T_MODE_DAMP, LIBGAIT_COMMAND_T_MODE_STOP};
  for (int m = 0; m < 2; m++) {
    cmd.mode = (int8_t)modes[m];
    lcm_loop_on_command(&L, buf, libgait_command_t_encode(buf, 0, sizeof buf, &cmd), now);
    st.utime = ut += 1000;
    now += 0.001;
    lcm_loop_on_state(&L, buf, enc_state(), now, now);
    libgait_motor_command_t mc = last_motor(&rec);
    CHECK(mc.mode == modes[m] && mc.state_utime == ut && damping_cmd(&mc), "operator mode %d answered with kd > 0 damping",
          modes[m]);
    CHECK(!L.damping, "operator damping is not the safety latch");
  }
  cmd.mode = LIBGAIT_COMMAND_T_MODE_STAND;
  lcm_loop_on_command(&L, buf, libgait_command_t_encode(buf, 0, sizeof buf, &cmd), now);
  st.utime = ut += 1000;
  now += 0.001;
  lcm_loop_on_state(&L, buf, enc_state(), now, now);
  CHECK(last_motor(&rec).mode == LIBGAIT_COMMAND_T_MODE_STAND, "STAND after DAMP/STOP answers in STAND");

  /* a 40 ms gap (hold 50 ms): no fault, the next state ticked normally */
  lcm_loop_poll(&L, now + 0.040);
  now += 0.040;
  st.utime = ut += 40000;
  lcm_loop_on_state(&L, buf, enc_state(), now, now);
  CHECK(!L.damping && L.faults_seen == 0 && last_motor(&rec).mode == LIBGAIT_COMMAND_T_MODE_STAND,
        "a 40 ms gap is held (faults 0x%x)", (unsigned)L.faults_seen);

  /* a late answer: the state arrived 3.5 ms before it was handled */
  int64_t dm = L.deadline_misses, h3 = L.late_hist[3];
  st.utime = ut += 1000;
  now += 0.001;
  lcm_loop_on_state(&L, buf, enc_state(), now, now - 0.0035);
  CHECK(L.deadline_misses == dm + 1 && L.late_hist[3] == h3 + 1, "a 3.5 ms late answer: a miss, in bin 3");

  /* silence past the hold window: damping at once, then one every 10 ms, evenly */
  double t_last = now;
  int n0 = rec.n_motor;
  double sent[64];
  int ns = 0;
  for (int k = 1; k <= 200; k++) {
    double t = t_last + 1e-3 * k;
    int nm = rec.n_motor;
    lcm_loop_poll(&L, t);
    if (rec.n_motor > nm && ns < 64) sent[ns++] = t;
  }
  CHECK(L.damping && L.damping_reason == LIBGAIT_STATUS_T_FAULT_STATE_TIMEOUT, "silence latches damping");
  CHECK(rec.n_motor - n0 == ns, "one damping command per poll at most");
  CHECK(ns >= 15 && ns <= 16, "150 ms of damping at 100 Hz: %d commands", ns);
  CHECK(fabs(sent[0] - (t_last + 0.051)) < 1.5e-3, "the first at the hold window (%.4f s)", sent[0] - t_last);
  for (int i = 1; i < ns; i++) CHECK(fabs(sent[i] - sent[i - 1] - 0.010) < 1e-6, "damping interval %d: %.4f s", i, sent[i] - sent[i - 1]);
  CHECK(damping_cmd(&(libgait_motor_command_t){0}) == 0, "the damping predicate needs kd");
  libgait_motor_command_t mc = last_motor(&rec);
  CHECK(mc.state_utime == -1 && damping_cmd(&mc), "repeats are kd-only damping");
  /* states coming back do not end it; a STAND command does */
  st.utime = 5000;
  now = t_last + 0.3;
  lcm_loop_on_state(&L, buf, enc_state(), now, now);
  CHECK(L.damping && last_motor(&rec).mode == LIBGAIT_COMMAND_T_MODE_DAMP, "states alone do not end the latch");
  lcm_loop_on_command(&L, buf, libgait_command_t_encode(buf, 0, sizeof buf, &cmd), now);
  CHECK(!L.damping, "STAND ends it");
}

/* A QP that keeps failing (the robot reported upside down: a plausible state the QP cannot
 * solve) is answered with the core's fallback for max_qp_fails - 1 ticks, then latches damping. */
static void test_qp_failing(const gait_model *gm, gait_data *gd, const lcm_limits *lim, const gait_state *gs) {
  static lcm_loop L;
  static recorder rec;
  double now = 400;
  int64_t ut = 1000000;
  gait_state up = *gs;
  up.qpos[3] = 0; up.qpos[4] = 1; up.qpos[5] = 0; up.qpos[6] = 0;  /* 180 degrees about x */
  lcm_loop_opts o;
  lcm_loop_opts_default(&o);
  memset(&rec, 0, sizeof rec);
  lcm_loop_init(&L, gm, gd, lim, &o, rec_publish, &rec);
  lcm_state_from_gait(&up, &st);
  int first_fail = -1, latched_at = -1;
  for (int k = 0; k < 3 * o.max_qp_fails && latched_at < 0; k++) {
    st.utime = ut += 1000;
    now += 0.001;
    lcm_loop_on_state(&L, buf, enc_state(), now, now);
    if (L.out.fallback && first_fail < 0) first_fail = k;
    if (L.damping) latched_at = k;
  }
  CHECK(first_fail >= 0, "the upside-down state makes the QP fail");
  CHECK(latched_at == first_fail + o.max_qp_fails - 1, "latched after %d failures in a row (at %d, first %d)", o.max_qp_fails,
        latched_at, first_fail);
  CHECK(L.damping_reason == LIBGAIT_STATUS_T_FAULT_QP_FAILING && L.fault_count[LIBGAIT_STATUS_T_FAULT_QP_FAILING] == 1,
        "qp_failing fault (%s)", L.last_fault);
  CHECK(L.qp_fallbacks == o.max_qp_fails, "fallbacks counted (%lld)", (long long)L.qp_fallbacks);
  libgait_motor_command_t mc = last_motor(&rec);
  CHECK(mc.mode == LIBGAIT_COMMAND_T_MODE_DAMP && mc.state_utime == ut && damping_cmd(&mc), "answered with damping");
  CHECK(L.tick_worst_us > 0 && L.qp_iter_max > 0, "worst tick %.0f us, %d QP iterations", L.tick_worst_us, L.qp_iter_max);
}

int main(void) {
  gait_config cfg;
  gait_config_default(&cfg);
  cfg.allow_untrained = 1;
  char err[600];
  gait_model *gm = NULL;
  gait_data *gd = NULL;
  static lcm_limits lim;
  static lcm_loop L;
  recorder rec;
  memset(&rec, 0, sizeof rec);
  int rc = gait_model_load(&cfg, &gm, err, sizeof err);
  CHECK(rc == GAIT_OK, "gait_model_load: %s", err);
  if (rc) return test_report("lcm_loop");
  CHECK(gait_data_make(gm, &gd) == GAIT_OK, "gait_data_make");
  rc = lcm_limits_from_model(gm, &lim);
  CHECK(rc == GAIT_OK, "lcm_limits_from_model: %s", gait_strerror(rc));
  int nlim = 0;
  for (int j = 0; j < GAIT_NJ; j++) nlim += lim.limited[j];
  CHECK(nlim >= 20, "the model limits most joints (%d of %d)", nlim, GAIT_NJ);
  for (int i = 0; i < GAIT_NU; i++) CHECK(lim.kd_damp[i] > 0, "damping gain of motor %d", i);

  lcm_loop_opts o;
  lcm_loop_opts_default(&o);
  o.hold_s = 0.005;
  o.max_rejects = 5;
  CHECK(lcm_loop_init(&L, gm, gd, &lim, &o, rec_publish, &rec) == GAIT_OK, "init");
  o.hold_s = 0;
  static lcm_loop bad;
  CHECK(lcm_loop_init(&bad, gm, gd, &lim, &o, rec_publish, &rec) == GAIT_E_INVAL, "zero timeout refused");

  gait_state gs;
  memset(&gs, 0, sizeof gs);
  gait_stand_pose(gm, gs.qpos);
  lcm_state_from_gait(&gs, &st);
  double now = 100.0;
  int64_t ut = 1000;

  /* answers: one motor command per state, naming it */
  for (int k = 0; k < 3; k++) {
    st.utime = ut += 1000;
    now += 0.001;
    lcm_loop_on_state(&L, buf, enc_state(), now, now);
  }
  CHECK(rec.n_motor == 3, "3 states, %d motor commands", rec.n_motor);
  libgait_motor_command_t mc = last_motor(&rec);
  CHECK(mc.state_utime == ut, "answers state %lld, got %lld", (long long)ut, (long long)mc.state_utime);
  CHECK(mc.mode == LIBGAIT_COMMAND_T_MODE_STAND, "stand mode");

  /* each reject kind: counted, not answered, named */
  struct { const char *what; int kind; } cases[] = {
    {"nan qvel", LIBGAIT_STATUS_T_FAULT_NONFINITE}, {"inf qpos", LIBGAIT_STATUS_T_FAULT_NONFINITE},
    {"quaternion", LIBGAIT_STATUS_T_FAULT_QUATERNION}, {"joint range", LIBGAIT_STATUS_T_FAULT_JOINT_RANGE},
    {"repeat utime", LIBGAIT_STATUS_T_FAULT_UTIME}, {"older utime", LIBGAIT_STATUS_T_FAULT_UTIME},
    {"utime jump", LIBGAIT_STATUS_T_FAULT_UTIME}, {"garbage", LIBGAIT_STATUS_T_FAULT_DECODE},
    {"truncated", LIBGAIT_STATUS_T_FAULT_DECODE},
  };
  int jr = -1;
  for (int j = 0; j < GAIT_NJ && jr < 0; j++) if (lim.limited[j]) jr = j;
  for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
    libgait_state_t good = st;
    int64_t before = L.fault_count[cases[c].kind];
    int nm = rec.n_motor, len;
    st.utime = ut + 1000;
    switch (c) {
      case 0: st.qvel[9] = NAN; break;
      case 1: st.qpos[12] = INFINITY; break;
      case 2: st.qpos[3] = 0.9; break;
      case 3: st.qpos[7 + jr] = lim.hi[jr] + 0.5; break;
      case 4: st.utime = ut; break;
      case 5: st.utime = ut - 5000; break;
      case 6: st.utime = ut + 5000000; break;
      default: break;
    }
    len = enc_state();
    if (c == 7) { memset(buf, 0xA5, 64); len = 64; }
    if (c == 8) len -= 8;
    now += 0.001;
    lcm_loop_on_state(&L, buf, len, now, now);
    CHECK(L.fault_count[cases[c].kind] == before + 1, "%s counted as %s", cases[c].what, lcm_loop_fault_name(cases[c].kind));
    CHECK(rec.n_motor == nm, "%s not answered", cases[c].what);
    st = good;
    /* a good state in between keeps the reject run short */
    st.utime = ut += 1000;
    now += 0.001;
    lcm_loop_on_state(&L, buf, enc_state(), now, now);
    CHECK(rec.n_motor == nm + 1, "good state after %s answered", cases[c].what);
  }
  CHECK(!L.damping, "isolated rejects do not latch damping");
  check_status(&L, &rec, now, "decode,nonfinite,quaternion,joint_range,utime", 0, "");

  /* a run of rejects latches damping; states are then answered with damping; STAND ends it */
  for (int k = 0; k < o.max_rejects; k++) {
    st.utime = ut + 1000;
    st.qvel[0] = NAN;
    now += 0.001;
    lcm_loop_on_state(&L, buf, enc_state(), now, now);
  }
  st.qvel[0] = 0;
  CHECK(L.damping, "reject storm latches damping");
  mc = last_motor(&rec);
  CHECK(mc.mode == LIBGAIT_COMMAND_T_MODE_DAMP && mc.state_utime == -1, "damping published at once");
  double kdsum = 0, tsum = 0;
  for (int i = 0; i < GAIT_NU; i++) { kdsum += mc.kd[i]; tsum += fabs(mc.tau[i]) + fabs(mc.kp[i]); }
  CHECK(kdsum > 0 && tsum == 0, "damping is kd only (kd sum %g, |tau|+|kp| %g)", kdsum, tsum);
  st.utime = ut += 1000;
  now += 0.001;
  lcm_loop_on_state(&L, buf, enc_state(), now, now);
  mc = last_motor(&rec);
  CHECK(mc.mode == LIBGAIT_COMMAND_T_MODE_DAMP && mc.state_utime == ut, "valid state answered with damping");
  check_status(&L, &rec, now, "decode,nonfinite,quaternion,joint_range,utime,reject_storm", 1, "reject_storm");
  libgait_command_t cmd = {0};
  cmd.mode = LIBGAIT_COMMAND_T_MODE_DAMP;
  int clen = libgait_command_t_encode(buf, 0, sizeof buf, &cmd);
  lcm_loop_on_command(&L, buf, clen, now);
  CHECK(L.damping, "a DAMP command does not end safety damping");
  cmd.mode = 7;
  clen = libgait_command_t_encode(buf, 0, sizeof buf, &cmd);
  lcm_loop_on_command(&L, buf, clen, now);
  CHECK(L.fault_count[LIBGAIT_STATUS_T_FAULT_COMMAND] == 1 && L.damping, "mode 7 rejected");
  cmd.mode = LIBGAIT_COMMAND_T_MODE_STAND;
  clen = libgait_command_t_encode(buf, 0, sizeof buf, &cmd);
  lcm_loop_on_command(&L, buf, clen, now);
  CHECK(!L.damping, "STAND ends damping");
  st.utime = ut += 1000;
  now += 0.001;
  lcm_loop_on_state(&L, buf, enc_state(), now, now);
  mc = last_motor(&rec);
  CHECK(mc.mode == LIBGAIT_COMMAND_T_MODE_STAND && mc.state_utime == ut, "answers in STAND again");

  /* silence: damping after the timeout, not before; any utime re-syncs after it */
  lcm_loop_poll(&L, now + 0.004);
  CHECK(!L.damping, "no timeout at 4 ms");
  int nm = rec.n_motor;
  lcm_loop_poll(&L, now + 0.006);
  CHECK(L.damping && L.damping_reason == LIBGAIT_STATUS_T_FAULT_STATE_TIMEOUT, "timeout at 6 ms latches damping");
  CHECK(rec.n_motor == nm + 1 && last_motor(&rec).mode == LIBGAIT_COMMAND_T_MODE_DAMP, "damping sent on timeout");
  now += 0.5;
  st.utime = 5000;  /* robot restarted its clock */
  lcm_loop_on_state(&L, buf, enc_state(), now, now);
  mc = last_motor(&rec);
  CHECK(mc.mode == LIBGAIT_COMMAND_T_MODE_DAMP && mc.state_utime == 5000, "after the timeout: accepted, damped");
  check_status(&L, &rec, now, "decode,nonfinite,quaternion,joint_range,utime,reject_storm,state_timeout,command", 1,
               "state_timeout");
  cmd.mode = LIBGAIT_COMMAND_T_MODE_WALK;
  cmd.v_x = 0.3;
  clen = libgait_command_t_encode(buf, 0, sizeof buf, &cmd);
  lcm_loop_on_command(&L, buf, clen, now);
  CHECK(!L.damping && L.cmd.mode == GAIT_MODE_WALK && L.cmd.vx == 0.3, "WALK ends damping");
  ut = 5000;

  /* no allocation per message: good states, rejects, commands, polls with status */
  int ok = 1;
  alloc_count_begin();
  for (int k = 0; k < 2000; k++) {
    st.utime = ut += 1000;
    now += 0.001;
    lcm_loop_on_state(&L, buf, enc_state(), now, now);
    if (k % 100 == 7) {  /* a reject */
      st.qvel[3] = NAN;
      st.utime = ut + 1000;
      lcm_loop_on_state(&L, buf, enc_state(), now, now);
      st.qvel[3] = 0;
    }
    if (k % 100 == 8) {  /* rejects of the other kinds */
      st.utime = ut + 1000;
      st.qpos[20] = INFINITY;
      lcm_loop_on_state(&L, buf, enc_state(), now, now);
      st.qpos[20] = gs.qpos[20];
      st.qpos[3] = 2;
      lcm_loop_on_state(&L, buf, enc_state(), now, now);
      st.qpos[3] = gs.qpos[3];
      st.utime = ut;
      lcm_loop_on_state(&L, buf, enc_state(), now, now);
      lcm_loop_on_state(&L, buf, 17, now, now);
    }
    if (k % 100 == 9) {  /* implausible ones */
      st.utime = ut + 1000;
      st.qpos[0] = 1e300;
      lcm_loop_on_state(&L, buf, enc_state(), now, now);
      st.qpos[0] = gs.qpos[0];
      st.qvel[0] = 1e6;
      lcm_loop_on_state(&L, buf, enc_state(), now, now);
      st.qvel[0] = 0;
      st.utime = INT64_MIN;
      lcm_loop_on_state(&L, buf, enc_state(), now, now);
    }
    if (k % 100 == 50) lcm_loop_on_command(&L, buf, 3, now);
    lcm_loop_poll(&L, now);
  }
  long nalloc = alloc_count_end();
  ok = !L.damping;
  CHECK(nalloc == 0, "%ld allocations in 2000 handled states", nalloc);
  CHECK(ok, "no damping in the allocation run (reason %d)", L.damping_reason);

  /* deferred: a backlog of states is checked whole, only the newest is ticked and answered */
  L.defer = 1;
  int nm0 = rec.n_motor;
  int64_t sk = L.states_skipped;
  for (int k = 0; k < 3; k++) {
    st.utime = ut += 1000;
    lcm_loop_on_state(&L, buf, enc_state(), now, now);
  }
  st.utime = ut + 1000;
  st.qpos[3] = 3;  /* a bad one in the backlog is still counted */
  int64_t nq = L.fault_count[LIBGAIT_STATUS_T_FAULT_QUATERNION];
  lcm_loop_on_state(&L, buf, enc_state(), now, now);
  st.qpos[3] = gs.qpos[3];
  CHECK(rec.n_motor == nm0, "nothing answered before the flush");
  lcm_loop_flush(&L, now);
  CHECK(rec.n_motor == nm0 + 1 && last_motor(&rec).state_utime == ut, "the newest state answered");
  CHECK(L.states_skipped == sk + 2, "two superseded states skipped (%lld)", (long long)(L.states_skipped - sk));
  CHECK(L.fault_count[LIBGAIT_STATUS_T_FAULT_QUATERNION] == nq + 1, "reject in the backlog counted");
  lcm_loop_flush(&L, now);
  CHECK(rec.n_motor == nm0 + 1, "a second flush answers nothing");
  L.defer = 0;

  test_plausibility(gm, gd, &lim, &gs);
  test_command_check(gm, gd, &lim);
  test_yaw_rate_command(gm, gd, &lim, &gs);
  test_damping(gm, gd, &lim, &gs);
  test_qp_failing(gm, gd, &lim, &gs);

  /* shutdown: damping, then a status naming the signal */
  nm = rec.n_motor;
  lcm_loop_shutdown(&L, now, LIBGAIT_STATUS_T_FAULT_SIGNAL);
  CHECK(rec.n_motor == nm + 1 && last_motor(&rec).mode == LIBGAIT_COMMAND_T_MODE_DAMP, "damping on shutdown");
  libgait_status_t s;
  if (libgait_status_t_decode(rec.status, 0, rec.status_len, &s) == rec.status_len) {
    CHECK(strstr(s.fault_names, "signal") != NULL, "final status names the signal: %s", s.fault_names);
    CHECK(s.damping == 1, "final status: damping");
    libgait_status_t_decode_cleanup(&s);
  } else CHECK(0, "final status decodes");
  gait_data_free(gd);
  gait_model_free(gm);
  return test_report("lcm_loop");
}
