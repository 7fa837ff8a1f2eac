/* gaitctl bench tick: the controller tick (robot terms + QP build + OSQP solve) timed tick by tick,
 * beside a controller that solves on the full QP patterns only (no lean torque rows) on the same states,
 * along a walking run in MuJoCo (the plant step is not timed), median and p99; then the same QPs
 * replayed through the generated C solver alone and, in the same run, through OSQP's Python
 * interface (libgait/codegen/bench_qp.py) with the same settings and warm starts: in both replays each
 * contact state's solver starts from its own last QP (the controller maps the last solution across a
 * change of state, which the replays leave out alike). */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>
#include "cli.h"
#include "gait/gait.h"
#include "gait/plant.h"
#include "robot.h"
#include "tsc.h"

static int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}
static void quantiles(double *t, int n, double *med, double *p99, double *mx) {
  qsort(t, (size_t)n, sizeof *t, cmp_double);
  *med = t[n / 2];
  *p99 = t[(int)(0.99 * (n - 1))];
  *mx = t[n - 1];
}
/* this thread's CPU time: on a shared, oversubscribed machine the wall-clock figures include time
 * the thread spent preempted; both are reported */
static inline double cpu_us(void) {
  struct timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e6 + ts.tv_nsec * 1e-3;
}

static const char *USAGE =
  "[--speed VX] [--duration S] [--qp-ticks N] [--no-python] [--python PATH]\n"
  "\nWalks the robot in MuJoCo (0.5 s standing, then --duration s at --speed) and times every\n"
  "controller tick, beside a second controller that solves every QP on the full patterns (all\n"
  "torque rows) on the same states; replays the last --qp-ticks QPs through the generated solver\n"
  "and through OSQP's Python interface (same settings, warm-started) for the side-by-side figure.";

typedef struct {
  double speed, duration;
  int qp_ticks, no_python;
  const char *python;
} bt_opts;

/* The walking run's records: per walking tick the timings, QP iterations and state; the last
 * qp_ticks QPs as records of their pattern and values (the largest pattern sets the stride). */
typedef struct {
  int n_stand, n_walk, n;
  double *t_tick, *c_tick, *c_full, *t_terms, *iters, *iters_full;
  double (*states)[GAIT_NQ + GAIT_NV];
  double *rec;
  size_t rec_stride;
  int nrec;
  long fallbacks;
  double dist;
} bt_walk;

static void bt_walk_free(bt_walk *w) {
  free(w->t_tick); free(w->c_tick); free(w->c_full); free(w->t_terms);
  free(w->iters); free(w->iters_full); free(w->states); free(w->rec);
}

/* Returns CLI_OK, CLI_USAGE (message printed) or -1 after --help. */
static int bt_parse(int argc, char **argv, bt_opts *o) {
  *o = (bt_opts){0.5, 5.0, 2000, 0, NULL};
  const cli_opt opts[] = {
    {"--speed", OPT_DOUBLE, &o->speed, "VX", "walking speed, m/s (default 0.5)", NULL},
    {"--duration", OPT_DOUBLE, &o->duration, "S", "walking time, s (default 5)", NULL},
    {"--qp-ticks", OPT_INT, &o->qp_ticks, "N", "QPs replayed by the C and Python solvers (default 2000)", NULL},
    {"--no-python", OPT_FLAG, &o->no_python, "", "skip the OSQP Python baseline", NULL},
    {"--python", OPT_STRING, &o->python, "PATH", "python with osqp (default: the source tree's .venv)", NULL},
  };
  int rc = cli_parse("bench tick", USAGE, opts, (int)(sizeof opts / sizeof opts[0]), argc, argv);
  if (rc) return rc;
  if (!(o->duration >= 1 && o->duration <= 60)) return cli_usage_error("bench tick", "--duration must be 1..60 s");
  if (!(fabs(o->speed) <= 1.5)) return cli_usage_error("bench tick", "--speed must be within +-1.5 m/s");
  if (o->qp_ticks < 100 || o->qp_ticks > 20000) return cli_usage_error("bench tick", "--qp-ticks must be 100..20000");
  return CLI_OK;
}

/* Appends the controller's last QP to the records (allocated at the first). */
static int bt_record_qp(bt_walk *w, const gait_tsc_qp *qp, int cap) {
  if (!w->rec) {
    for (int k = 0; k < gait_tsc_patterns(); k++) {
      gait_tsc_qp pk;
      gait_tsc_pattern(k, &pk);
      size_t len = 1 + (size_t)(pk.p_nnz + pk.n + pk.a_nnz + 2 * pk.m);
      if (len > w->rec_stride) w->rec_stride = len;
    }
    if (!(w->rec = malloc(sizeof(double) * w->rec_stride * (size_t)cap))) return -1;
  }
  double *r = w->rec + w->rec_stride * (size_t)w->nrec++;
  *r++ = qp->pattern;
  memcpy(r, qp->Px, sizeof(double) * (size_t)qp->p_nnz); r += qp->p_nnz;
  memcpy(r, qp->q, sizeof(double) * (size_t)qp->n); r += qp->n;
  memcpy(r, qp->Ax, sizeof(double) * (size_t)qp->a_nnz); r += qp->a_nnz;
  memcpy(r, qp->l, sizeof(double) * (size_t)qp->m); r += qp->m;
  memcpy(r, qp->u, sizeof(double) * (size_t)qp->m);
  return 0;
}

/* The per-tick arrays of a walk of n_walk ticks. */
static int bt_walk_alloc(bt_walk *w, int n_walk) {
  w->t_tick = malloc(sizeof(double) * (size_t)n_walk);
  w->t_terms = malloc(sizeof(double) * (size_t)n_walk);
  w->c_tick = malloc(sizeof(double) * (size_t)n_walk);
  w->c_full = malloc(sizeof(double) * (size_t)n_walk);
  w->iters_full = malloc(sizeof(double) * (size_t)n_walk);
  w->iters = malloc(sizeof(double) * (size_t)n_walk);
  w->states = malloc(sizeof *w->states * (size_t)n_walk);
  if (!w->t_tick || !w->t_terms || !w->c_tick || !w->c_full || !w->iters_full || !w->iters || !w->states) {
    fprintf(stderr, "gaitctl bench tick: out of memory\n");
    return CLI_FAIL;
  }
  return CLI_OK;
}

/* 0.5 s standing, then walking: every tick of gd timed (CPU and wall), the full-pattern controller
 * gd_full on the same state timed beside it (its torques are not applied), the plant stepped with
 * gd's torques. Returns CLI_OK, or CLI_FAIL after a message (a fault, a fall, no memory). */
static int bt_walk_run(const bt_opts *o, gait_model *gm, gait_plant *plant, gait_data *gd, gait_data *gd_full,
                       bt_walk *w) {
  const double tick_dt = gait_model_config(gm)->tick_dt;
  w->n_stand = 500;
  w->n_walk = (int)lround(o->duration * 1000);
  w->n = w->n_stand + w->n_walk;
  const int n_walk = w->n_walk, qp_ticks = o->qp_ticks > n_walk ? n_walk : o->qp_ticks;
  if (bt_walk_alloc(w, n_walk)) return CLI_FAIL;
  gait_tsc_set_lean(gait_data_tsc(gd_full), 0);
  double q0[GAIT_NQ];
  gait_stand_pose(gm, q0);
  gait_plant_reset(plant, q0, NULL);
  gait_state s;
  gait_output out, out_full;
  gait_plant_state(plant, &s);
  gait_reset(gm, gd, &s);
  gait_reset(gm, gd_full, &s);
  gait_command cmd = {GAIT_MODE_STAND, 0, 0, 1.0, 0};
  gait_tsc_qp qp;
  int rc, fell = 0;
  for (int k = 0; k < w->n; k++) {
    if (k == w->n_stand) { cmd.mode = GAIT_MODE_WALK; cmd.vx = o->speed; }
    gait_plant_state(plant, &s);
    double c0 = cpu_us(), t0 = (1e-3 * (double)gait_clock_ns());
    rc = gait_tick(gm, gd, &s, &cmd, &out);
    double t1 = (1e-3 * (double)gait_clock_ns()), c1 = cpu_us();
    if (!gait_tick_has_torque(rc)) { fprintf(stderr, "gaitctl bench tick: tick: %s\n", gait_strerror(rc)); fell = 1; break; }
    double c2 = cpu_us();
    rc = gait_tick(gm, gd_full, &s, &cmd, &out_full);
    double c3 = cpu_us();
    if (!gait_tick_has_torque(rc)) { fprintf(stderr, "gaitctl bench tick: full-pattern tick: %s\n", gait_strerror(rc)); fell = 1; break; }
    if (k >= w->n_stand) {
      int i = k - w->n_stand;
      w->t_tick[i] = t1 - t0;
      w->c_tick[i] = c1 - c0;
      w->c_full[i] = c3 - c2;
      w->iters[i] = out.qp_iter;
      w->iters_full[i] = out_full.qp_iter;
      memcpy(w->states[i], s.qpos, sizeof s.qpos);
      memcpy(w->states[i] + GAIT_NQ, s.qvel, sizeof s.qvel);
      if (i >= n_walk - qp_ticks && gait_tsc_last_qp(gait_data_tsc(gd), &qp) == GAIT_OK &&
          bt_record_qp(w, &qp, qp_ticks)) {
        fprintf(stderr, "gaitctl bench tick: out of memory\n");
        return CLI_FAIL;
      }
    }
    gait_plant_set_torque(plant, out.tau);
    if (gait_plant_step(plant, tick_dt) || gait_plant_fallen(plant) != GAIT_UPRIGHT) { fell = 1; break; }
  }
  if (fell) { fprintf(stderr, "gaitctl bench tick: the robot fell; no figures\n"); return CLI_FAIL; }
  w->fallbacks = out.fallbacks;
  w->dist = s.qpos[0] - q0[0];
  return CLI_OK;
}

/* The robot terms alone (MuJoCo's stages), on the recorded states, into w->t_terms. */
static int bt_time_terms(gait_plant *plant, bt_walk *w) {
  char err[600];
  gait_robot *r = NULL;
  static gait_robot_terms terms;
  if (gait_robot_make(gait_plant_mjmodel(plant), &r, err, sizeof err)) {
    fprintf(stderr, "gaitctl bench tick: %s\n", err);
    return CLI_FAIL;
  }
  for (int i = 0; i < w->n_walk; i++) {
    double t0 = cpu_us();
    gait_robot_update(r, w->states[i], w->states[i] + GAIT_NQ, &terms);
    w->t_terms[i] = cpu_us() - t0;
  }
  gait_robot_free(r);
  return CLI_OK;
}

/* The tick's figures: both controllers' times and iterations, the terms, the lean re-solves. Sorts
 * the arrays. */
static void bt_report_walk(const bt_opts *o, bt_walk *w, long resolves) {
  const int n_walk = w->n_walk;
  double med, p99, mx, tmed, tp99, tmx, imed, ip99, imx, cmed_t, cp99_t, cmx_t;
  double isum = 0;
  for (int i = 0; i < n_walk; i++) isum += w->iters[i];
  quantiles(w->t_tick, n_walk, &med, &p99, &mx);
  quantiles(w->c_tick, n_walk, &cmed_t, &cp99_t, &cmx_t);
  quantiles(w->t_terms, n_walk, &tmed, &tp99, &tmx);
  quantiles(w->iters, n_walk, &imed, &ip99, &imx);
  printf("bench tick: %d ticks walking at %.2f m/s (%.2f m, %ld QP fallbacks), one core\n", n_walk, o->speed, w->dist,
         w->fallbacks);
  printf("  (cpu: this thread's CPU time; wall: includes preemption by other processes)\n");
  printf("  %-44s median %7.1f us  p99 %7.1f us  max %7.1f us  cpu\n", "controller tick (terms + QP build + solve)", cmed_t, cp99_t, cmx_t);
  printf("  %-44s median %7.1f us  p99 %7.1f us  max %7.1f us  wall\n", "", med, p99, mx);
  printf("  %-44s median %7.1f us  p99 %7.1f us  cpu\n", "  of which robot terms (MuJoCo stages)", tmed, tp99);
  printf("  %-44s mean %.1f  median %.0f  p99 %.0f  max %.0f\n", "QP iterations per tick", isum / n_walk, imed, ip99, imx);
  printf("  %-44s %ld of %d ticks\n", "lean solves redone on the full pattern", resolves, w->n);
  double fmed, fp99, fmx, fimed, fip99, fimx, fsum = 0;
  for (int i = 0; i < n_walk; i++) fsum += w->iters_full[i];
  quantiles(w->c_full, n_walk, &fmed, &fp99, &fmx);
  quantiles(w->iters_full, n_walk, &fimed, &fip99, &fimx);
  printf("  %-44s median %7.1f us  p99 %7.1f us  max %7.1f us  cpu\n", "the same ticks on the full patterns only", fmed, fp99, fmx);
  printf("  %-44s mean %.1f  median %.0f  p99 %.0f  max %.0f\n", "  its QP iterations per tick", fsum / n_walk, fimed, fip99, fimx);
}

/* The recorded QPs through the generated C solver alone, on a QP of its own (the controllers'
 * workspaces must be free). */
static int bt_replay_c(gait_plant *plant, const bt_walk *w) {
  char err[600];
  gait_robot *rr = NULL;
  gait_tsc *ts = NULL;
  if (gait_robot_make(gait_plant_mjmodel(plant), &rr, err, sizeof err) || gait_tsc_make(rr, &ts, err, sizeof err)) {
    fprintf(stderr, "gaitctl bench tick: %s\n", err);
    gait_robot_free(rr);
    return CLI_FAIL;
  }
  double *t_qp = malloc(sizeof(double) * (size_t)(w->nrec + 1)), *it_qp = malloc(sizeof(double) * (size_t)(w->nrec + 1));
  if (!t_qp || !it_qp) {
    fprintf(stderr, "gaitctl bench tick: out of memory\n");
    free(t_qp); free(it_qp); gait_tsc_free(ts); gait_robot_free(rr);
    return CLI_FAIL;
  }
  int seen[8] = {0}, ntimed = 0;
  for (int k = 0; k < w->nrec; k++) {
    const double *r = w->rec + w->rec_stride * (size_t)k;
    const int pat = (int)r[0];
    gait_tsc_qp pk;
    gait_tsc_pattern(pat, &pk);
    const double *Px = r + 1, *qv = Px + pk.p_nnz, *Ax = qv + pk.n, *l = Ax + pk.a_nnz, *u = l + pk.m;
    int it = 0, st = 0;
    double t0 = cpu_us();
    gait_tsc_solve_qp(ts, pat, Px, qv, Ax, l, u, &it, &st);
    double dt = cpu_us() - t0;
    if (!seen[pat]++) continue;   /* each pattern's first QP is a cold start */
    t_qp[ntimed] = dt;
    it_qp[ntimed++] = it;
  }
  double cmed, cp99, cmx, cimed, cip99, cimx;
  quantiles(t_qp, ntimed, &cmed, &cp99, &cmx);
  quantiles(it_qp, ntimed, &cimed, &cip99, &cimx);
  printf("  %-44s median %7.1f us  p99 %7.1f us  cpu  iterations median %.0f p99 %.0f  (%d QPs)\n",
         "QP update + solve, generated C (OSQP 1.1.3)", cmed, cp99, cimed, cip99, ntimed);
  free(t_qp); free(it_qp);
  gait_tsc_free(ts);
  gait_robot_free(rr);
  return CLI_OK;
}

/* The recorded QPs through OSQP's Python interface (libgait/codegen/bench_qp.py), which prints its
 * own line. The file it reads: npat, nrec, stride; per pattern n, m, p_nnz, a_nnz and its CSC
 * arrays; then the records. */
static int bt_replay_python(const bt_opts *o, const bt_walk *w) {
  char path[512], cmdline[2048], py[512];
  snprintf(path, sizeof path, "/tmp/gaitctl-bench-qp-%d.bin", (int)getpid());
  FILE *f = fopen(path, "wb");
  if (!f) { fprintf(stderr, "gaitctl bench tick: cannot write %s\n", path); return CLI_FAIL; }
  int32_t hdr[3] = {gait_tsc_patterns(), w->nrec, (int32_t)w->rec_stride};
  fwrite(hdr, sizeof hdr, 1, f);
  int32_t tmp[2048];
  for (int k = 0; k < gait_tsc_patterns(); k++) {
    gait_tsc_qp pk;
    gait_tsc_pattern(k, &pk);
    int32_t dims[4] = {pk.n, pk.m, pk.p_nnz, pk.a_nnz};
    fwrite(dims, sizeof dims, 1, f);
    const int *arrs[4] = {pk.P_p, pk.P_i, pk.A_p, pk.A_i};
    int lens[4] = {pk.n + 1, pk.p_nnz, pk.n + 1, pk.a_nnz};
    for (int a = 0; a < 4; a++) {
      for (int i = 0; i < lens[a]; i++) tmp[i] = arrs[a][i];
      fwrite(tmp, sizeof(int32_t), (size_t)lens[a], f);
    }
  }
  fwrite(w->rec, sizeof(double), w->rec_stride * (size_t)w->nrec, f);
  fclose(f);
  if (o->python) snprintf(py, sizeof py, "%s", o->python);
  else snprintf(py, sizeof py, "%s/.venv/bin/python", GAIT_SOURCE_DIR);
  snprintf(cmdline, sizeof cmdline, "'%s' '%s/libgait/codegen/bench_qp.py' '%s'", py, GAIT_SOURCE_DIR, path);
  fflush(stdout);
  int st = system(cmdline);
  remove(path);
  if (st != 0) { fprintf(stderr, "gaitctl bench tick: the Python baseline failed (%s)\n", cmdline); return CLI_FAIL; }
  return CLI_OK;
}

int bench_tick(int argc, char **argv) {
  bt_opts o;
  int rc = bt_parse(argc, argv, &o);
  if (rc) return rc < 0 ? CLI_OK : rc;

  char err[600];
  gait_config cfg;
  gait_config_default(&cfg);
  cfg.planner = GAIT_PLANNER_ALIP;
  cfg.model_path = cli_model_path(NULL);
  gait_model *gm = NULL;
  gait_data *gd = NULL, *gd_full = NULL;
  gait_plant *plant = NULL;
  bt_walk w;
  memset(&w, 0, sizeof w);
  if (gait_model_load(&cfg, &gm, err, sizeof err) || gait_plant_make(cfg.model_path, &plant, err, sizeof err)) {
    fprintf(stderr, "gaitctl bench tick: %s\n", err);
    rc = CLI_FAIL;
    goto done;
  }
  /* the alternative, in the same run: a second controller that solves every QP on the full pattern
   * (every torque row) follows the same states tick by tick */
  if ((rc = gait_data_make(gm, &gd)) || (rc = gait_data_make(gm, &gd_full))) {
    fprintf(stderr, "gaitctl bench tick: %s\n", gait_strerror(rc));
    rc = CLI_FAIL;
    goto done;
  }
  if ((rc = bt_walk_run(&o, gm, plant, gd, gd_full, &w)) || (rc = bt_time_terms(plant, &w))) goto done;
  bt_report_walk(&o, &w, gait_tsc_resolves(gait_data_tsc(gd)));
  /* the replay claims a QP workspace of its own: free the controllers' */
  gait_data_free(gd_full);
  gd_full = NULL;
  gait_data_free(gd);
  gd = NULL;
  if ((rc = bt_replay_c(plant, &w))) goto done;
  if (!o.no_python) rc = bt_replay_python(&o, &w);
done:
  bt_walk_free(&w);
  gait_data_free(gd_full);
  gait_data_free(gd);
  gait_plant_free(plant);
  gait_model_free(gm);
  return rc;
}
