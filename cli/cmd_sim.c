/* gaitctl sim: the controller (gait_tick, 1 kHz) against the MuJoCo plant (gait_plant), headless,
 * with velocity profiles, pushes, a per-planner-step CSV log and a fall check. */
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include "cli.h"
#include "gait/gait.h"
#include "gait/plant.h"
#include "world_opts.h"

static const char *USAGE =
  "[--planner alip|latent] [--speed VX] [--lateral VY] [--yaw-rate WZ] [--duration S] [--profile FILE]\n"
  "       [--push T,FX,FY,DUR]... [--height H] [--log FILE.csv] [--seed N] [--stand] ...\n"
  "       [--plant FILE] [world options]\n"
  "\nRuns the controller (gait_tick, 1 kHz, planner at 50 Hz) against MuJoCo, headless. A live status\n"
  "line goes to stderr when it is a terminal; a summary goes to stdout at the end (distance, velocity\n"
  "error, heading error, falls, QP fallbacks, the feet's smallest lateral distance and the landing\n"
  "targets clamped so they do not cross, tick time median/p99, real-time factor).\n"
  "\nTurning: --yaw-rate WZ (rad/s, |WZ| <= 1) turns the command frame while walking: (vx, vy) are\n"
  "meant in the world axes turned by the integral of WZ, and the torso's heading turns with it. So\n"
  "--speed 0.5 --yaw-rate 0.25 walks a circle of radius 2 m; --yaw-rate alone turns in place.\n"
  "\nPlanners: --planner alip (ALIP foot placement, walks) or latent (the default: encoder + PPO\n"
  "policy compiled in from weights/, N = --latent). The latent planner refuses to walk on weights\n"
  "marked untrained (one-line message, exit 2) unless --allow-untrained. Without --planner, untrained\n"
  "weights make it walk with ALIP instead and say so (gaitctl info shows which are trained).\n"
  "A velocity command outside the ranges the policy was trained on (its envelope: gaitctl info) is clamped\n"
  "to them for the latent planner; the summary's 'commands:' line counts the planner steps it clamped.\n"
  "--stand uses no planner.\n"
  "\n--profile FILE: lines 'time vx vy [height]' (s, m/s, m/s, m; spaces or commas; '#' starts a\n"
  "comment; times non-decreasing). The command is PIECEWISE LINEAR between points, held constant\n"
  "before the first and after the last; two points with the same time give a step change. Either\n"
  "every line has a height or none does (then --height applies). A yaw-rate column (wz, rad/s)\n"
  "needs a header line before the first point naming the columns in order, one of\n"
  "'# columns: time vx vy wz' and '# columns: time vx vy height wz'; every line then has exactly\n"
  "those ('# columns: time vx vy [height]' is accepted too). Default duration: the last time.\n"
  "--push T,FX,FY,DUR: a force FX, FY (N, world frame) on the base from T for DUR seconds; repeat\n"
  "the option or give several groups of four in one comma list.\n"
  "--log FILE.csv: one row per 50 Hz planner period: t, the 61-D state (q_* = qpos, qd_* = qvel),\n"
  "the command, the action a_* (p_sw^x, p_sw^y, v_x, v_y), vbar_* (the controller's average velocity),\n"
  "vwin_* (the sim's average base velocity over the last two steps), stance (0 left, 1 right), phase,\n"
  "the push force, QP iterations, fallback flag, feet_dy (the left sole centre's lateral distance\n"
  "from the right one, heading frame, m; negative: the legs cross, which the model's lack of\n"
  "self-collision would allow), yaw (the base's, rad in (-pi, pi]), cmd_wz (the commanded yaw\n"
  "rate, rad/s) and speed_trim (the latent planner's raise of the forward command, m/s; --speed-trim).\n"
  "The command logged is the one given, before the envelope and the trim. The state logged is the one the controller read (with the world's\n"
  "sensor noise and bias, if any). With --plant or a world option the log gets a sidecar, FILE.world.json\n"
  "(FILE.csv's name without .csv): the plant, the options given and every field of the world.\n"
  "A fall (torso pitch or roll > 1 rad against gravity, base height over the ground beneath it < 0.8 m)\n"
  "ends the run: exit status 1.\n"
  "Velocity error: mean |vwin - v^d| over the last half of the run, at most its last 10 s; v^d in\n"
  "the world frame (the command frame turned by the integral of wz).\n"
  "Heading error: RMS over the walk's ticks of the base yaw minus the commanded heading (the start\n"
  "yaw plus the integral of wz), wrapped to (-pi, pi].\n"
  "Exit status: 0 ok, 1 fell or failed, 2 bad usage or input.\n\n" WORLD_OPTS_HELP
  " The controller keeps --model.";

#define MAX_PUSH 64
typedef struct { double t, fx, fy, dur; } sim_push;
typedef struct { double t, vx, vy, h, wz; } sim_point;
#define SIM_PI 3.14159265358979323846

/* --- pushes ------------------------------------------------------------------------------------ */

static int parse_pushes(const char *arg, sim_push *p, int *n) {
  double v[4];
  int k = 0;
  const char *s = arg;
  for (;;) {
    char *end;
    errno = 0;
    double x = strtod(s, &end);
    if (end == s || errno || !isfinite(x)) return -1;
    v[k++] = x;
    if (k == 4) {
      if (v[0] < 0 || !(v[3] > 0) || *n >= MAX_PUSH) return -1;
      p[*n].t = v[0]; p[*n].fx = v[1]; p[*n].fy = v[2]; p[*n].dur = v[3];
      ++*n;
      k = 0;
    }
    if (*end == 0) break;
    if (*end != ',') return -1;
    s = end + 1;
  }
  return k == 0 ? 0 : -1;
}

/* --- profile ----------------------------------------------------------------------------------- */

typedef struct {
  sim_point *pt;
  int n;
  int has_h, has_wz;
} sim_profile;

/* '# columns: time vx vy [height] [wz]' (the comment's text after '#'): 1 and the layout when it is
 * such a header, 0 when the comment is not one, -1 when it starts like one but names other columns. */
static int profile_columns(const char *c, int *has_h, int *has_wz) {
  while (*c == ' ' || *c == '\t') c++;
  if (strncmp(c, "columns:", 8)) return 0;
  char names[5][16];
  int n = 0;
  const char *s = c + 8;
  for (;;) {
    while (*s == ' ' || *s == '\t' || *s == ',' || *s == '\r' || *s == '\n') s++;
    if (!*s) break;
    int len = 0;
    while (s[len] && s[len] != ' ' && s[len] != '\t' && s[len] != ',' && s[len] != '\r' && s[len] != '\n') len++;
    if (n == 5 || len >= 16) return -1;
    memcpy(names[n], s, (size_t)len);
    names[n++][len] = 0;
    s += len;
  }
  if (n < 3 || strcmp(names[0], "time") || strcmp(names[1], "vx") || strcmp(names[2], "vy")) return -1;
  int k = 3;
  *has_h = k < n && !strcmp(names[k], "height");
  if (*has_h) k++;
  *has_wz = k < n && !strcmp(names[k], "wz");
  if (*has_wz) k++;
  return k == n ? 1 : -1;
}

/* One-line error and CLI_USAGE on any problem. */
static int load_profile(const char *path, sim_profile *pr) {
  FILE *f = fopen(path, "r");
  if (!f) {
    fprintf(stderr, "gaitctl sim: --profile: cannot open '%s': %s\n", path, strerror(errno));
    return CLI_USAGE;
  }
  int cap = 64, line = 0, heights = -1, header = 0, h_cols = 0, wz_cols = 0;
  pr->pt = malloc(sizeof *pr->pt * (size_t)cap);
  pr->n = 0;
  char buf[1024];
  int rc = CLI_OK;
  while (rc == CLI_OK && fgets(buf, sizeof buf, f)) {
    line++;
    if (!strchr(buf, '\n') && !feof(f)) {
      fprintf(stderr, "gaitctl sim: %s:%d: line too long\n", path, line);
      rc = CLI_USAGE;
      break;
    }
    char *hash = strchr(buf, '#');
    if (hash) {
      int hh = 0, hw = 0, c = profile_columns(hash + 1, &hh, &hw);
      if (c && (header || pr->n > 0 || c < 0)) {
        fprintf(stderr, "gaitctl sim: %s:%d: %s\n", path, line,
                c < 0 ? "a columns header names 'time vx vy [height] [wz]' in that order"
                      : "the columns header must come once, before the first point");
        rc = CLI_USAGE;
        break;
      }
      if (c) { header = 1; h_cols = hh; wz_cols = hw; }
      *hash = 0;
    }
    double v[5];
    int k = 0;
    char *s = buf;
    for (;;) {
      while (*s == ' ' || *s == '\t' || *s == ',' || *s == '\r' || *s == '\n') s++;
      if (!*s) break;
      char *end;
      errno = 0;
      double x = strtod(s, &end);
      if (end == s || errno || !isfinite(x) || k == 5 ||
          !(*end == 0 || *end == ' ' || *end == '\t' || *end == ',' || *end == '\r' || *end == '\n')) {
        k = -1;
        break;
      }
      v[k++] = x;
      s = end;
    }
    if (k == 0) continue; /* blank or comment */
    if (header) {
      const int want = 3 + h_cols + wz_cols;
      if (k != want) {
        fprintf(stderr, "gaitctl sim: %s:%d: %d numbers, the columns header names %d\n", path, line, k < 0 ? 0 : k, want);
        rc = CLI_USAGE;
        break;
      }
      heights = h_cols;
    } else {
      if (k == 5) {
        fprintf(stderr, "gaitctl sim: %s:%d: a fifth number (wz) needs the header '# columns: time vx vy height wz'\n",
                path, line);
        rc = CLI_USAGE;
        break;
      }
      if (k < 3 || k > 4) {
        fprintf(stderr, "gaitctl sim: %s:%d: expected 'time vx vy [height]' (numbers)\n", path, line);
        rc = CLI_USAGE;
        break;
      }
      if (heights < 0) heights = k == 4;
      if (heights != (k == 4)) {
        fprintf(stderr, "gaitctl sim: %s:%d: either every line has a height or none does\n", path, line);
        rc = CLI_USAGE;
        break;
      }
    }
    const int has_h = heights == 1;
    const double wz = wz_cols ? v[k - 1] : 0.0;
    if (v[0] < 0 || (pr->n > 0 && v[0] < pr->pt[pr->n - 1].t)) {
      fprintf(stderr, "gaitctl sim: %s:%d: times must be >= 0 and non-decreasing\n", path, line);
      rc = CLI_USAGE;
      break;
    }
    if (wz_cols && !(fabs(wz) <= GAIT_YAW_RATE_MAX)) {
      fprintf(stderr, "gaitctl sim: %s:%d: wz %.3g rad/s is outside [-%g, %g]\n", path, line, wz, GAIT_YAW_RATE_MAX,
              GAIT_YAW_RATE_MAX);
      rc = CLI_USAGE;
      break;
    }
    if (has_h && !(v[3] > 0.3 && v[3] <= 1.5)) {
      fprintf(stderr, "gaitctl sim: %s:%d: height %.3g m is outside (0.3, 1.5]\n", path, line, v[3]);
      rc = CLI_USAGE;
      break;
    }
    if (pr->n == cap) {
      cap *= 2;
      sim_point *np = realloc(pr->pt, sizeof *np * (size_t)cap);
      if (!np) { fprintf(stderr, "gaitctl sim: out of memory\n"); rc = CLI_FAIL; break; }
      pr->pt = np;
    }
    sim_point *p = &pr->pt[pr->n++];
    p->t = v[0]; p->vx = v[1]; p->vy = v[2]; p->h = has_h ? v[3] : 0.0; p->wz = wz;
  }
  if (rc == CLI_OK && ferror(f)) {
    fprintf(stderr, "gaitctl sim: --profile: cannot read '%s'\n", path);
    rc = CLI_USAGE;
  }
  fclose(f);
  if (rc == CLI_OK && pr->n == 0) {
    fprintf(stderr, "gaitctl sim: %s: no points (expected lines 'time vx vy [height]')\n", path);
    rc = CLI_USAGE;
  }
  pr->has_h = heights == 1;
  pr->has_wz = wz_cols;
  return rc;
}

/* Piecewise linear; the last point of a group with equal times wins after that time. */
static void profile_at(const sim_profile *pr, double t, double *vx, double *vy, double *h, double *wz) {
  const sim_point *a = &pr->pt[0], *b = &pr->pt[pr->n - 1];
  if (t <= a->t) { *vx = a->vx; *vy = a->vy; *h = a->h; *wz = a->wz; return; }
  if (t >= b->t) { *vx = b->vx; *vy = b->vy; *h = b->h; *wz = b->wz; return; }
  int i = 0;
  while (i + 1 < pr->n && pr->pt[i + 1].t <= t) i++;
  a = &pr->pt[i];
  b = &pr->pt[i + 1];
  double w = (t - a->t) / (b->t - a->t); /* b->t > t >= a->t */
  *vx = a->vx + w * (b->vx - a->vx);
  *vy = a->vy + w * (b->vy - a->vy);
  *h = a->h + w * (b->h - a->h);
  *wz = a->wz + w * (b->wz - a->wz);
}

/* --- helpers ------------------------------------------------------------------------------------ */

static int cmp_float(const void *a, const void *b) {
  float x = *(const float *)a, y = *(const float *)b;
  return (x > y) - (x < y);
}

static void write_header(FILE *f) {
  static const char *base_q[7] = {"base_x", "base_y", "base_z", "quat_w", "quat_x", "quat_y", "quat_z"};
  static const char *base_v[6] = {"base_vx", "base_vy", "base_vz", "base_wx", "base_wy", "base_wz"};
  fprintf(f, "t");
  for (int i = 0; i < 7; i++) fprintf(f, ",q_%s", base_q[i]);
  for (int i = 0; i < GAIT_NJ; i++) fprintf(f, ",q_%s", gait_joint_name(i));
  for (int i = 0; i < 6; i++) fprintf(f, ",qd_%s", base_v[i]);
  for (int i = 0; i < GAIT_NJ; i++) fprintf(f, ",qd_%s", gait_joint_name(i));
  fprintf(f, ",cmd_vx,cmd_vy,cmd_height,a_psw_x,a_psw_y,a_vx,a_vy,vbar_x,vbar_y,vwin_x,vwin_y,"
             "stance,phase,push_fx,push_fy,qp_iter,fallback,feet_dy,yaw,cmd_wz,speed_trim\n");
}

/* Removes every --push occurrence from argv (so the strict parser never sees a repeated option)
 * and parses them. Returns CLI_OK or CLI_USAGE (message printed). */
static int take_pushes(int *argc, char **argv, sim_push *push, int *npush) {
  int j = 0;
  for (int i = 0; i < *argc; i++) {
    const char *a = argv[i], *v = NULL;
    if (!strcmp(a, "--push")) {
      if (i + 1 >= *argc) return cli_usage_error("sim", "--push needs a value (T,FX,FY,DUR)");
      v = argv[++i];
    } else if (!strncmp(a, "--push=", 7)) {
      v = a + 7;
    } else {
      argv[j++] = argv[i];
      continue;
    }
    if (parse_pushes(v, push, npush))
      return cli_usage_error("sim", "--push: '%s' is not T,FX,FY,DUR (s, N, N, s; T >= 0, DUR > 0; groups of four)", v);
  }
  *argc = j;
  return CLI_OK;
}

/* --- options ----------------------------------------------------------------------------------- */

/* A run's options, as given and checked. The seen_* flags tell an option given from its default. */
typedef struct {
  /* what the controller runs */
  const char *model;           /* --model, NULL: cli_model_path's default */
  gait_planner_kind kind;      /* --planner */
  int seen_planner;
  int stand, latent_n, allow_untrained;
  const char *policy;          /* --policy NAME, NULL: policy_nN */
  double height;               /* 0: the controller's default */
  double min_step_y, retarget_accel, speed_trim, speed_trim_settle;
  int seen_min_step_y, seen_retarget_accel, seen_speed_trim, seen_speed_trim_settle;
  /* the command */
  double speed, lateral, yaw_rate, duration;
  int seen_speed, seen_lateral, seen_yaw_rate, seen_duration;
  sim_profile prof;            /* --profile, prof.n == 0 without it */
  /* the start state and the perturbations (sim_perturb applies them each tick) */
  int seed, seen_seed;
  double noise;
  sim_push push[MAX_PUSH];
  int npush;
  world_opts wo;                /* --plant and the world (cli/world_opts.h) */
  /* outputs */
  const char *log_path;
  sim_view_opts vo;
} sim_opts;

/* Parses and checks argv into o. Returns CLI_OK, CLI_USAGE (message printed), or -1 after --help.
 * On CLI_OK o->prof may hold a profile (free o->prof.pt). */
static int sim_parse(int argc, char **argv, sim_opts *o) {
  memset(o, 0, sizeof *o);
  o->latent_n = 2;
  o->duration = 10;
  o->noise = 0.01;
  o->vo = (sim_view_opts){NULL, 0, 30, 640, 480};
  world_opts_init(&o->wo);
  int rc;
  char **av = malloc(sizeof(char *) * (size_t)(argc + 1));
  if (!av) return CLI_FAIL;
  memcpy(av, argv, sizeof(char *) * (size_t)argc);
  int ac = argc;
  if ((rc = take_pushes(&ac, av, o->push, &o->npush))) { free(av); return rc; }

  const char *planner = "latent", *profile_path = NULL, *push_dummy = NULL, *size = NULL;
  const cli_opt own[] = {
    {"--planner", OPT_STRING, &planner, "alip|latent", "foot placement: ALIP or the latent policy (default latent; ALIP while the policy is untrained)", &o->seen_planner},
    {"--speed", OPT_DOUBLE, &o->speed, "VX", "desired forward velocity v_x^d, m/s (default 0)", &o->seen_speed},
    {"--lateral", OPT_DOUBLE, &o->lateral, "VY", "desired lateral velocity v_y^d, m/s (default 0)", &o->seen_lateral},
    {"--yaw-rate", OPT_DOUBLE, &o->yaw_rate, "WZ", "commanded yaw rate, rad/s, |WZ| <= 1 (default 0: the heading is held; see above)", &o->seen_yaw_rate},
    {"--duration", OPT_DOUBLE, &o->duration, "S", "simulated seconds (default 10, or the profile's last time)", &o->seen_duration},
    {"--profile", OPT_STRING, &profile_path, "FILE", "velocity (and height) profile, piecewise linear (see above)", NULL},
    {"--push", OPT_STRING, &push_dummy, "T,FX,FY,DUR", "push the base: at T s, FX FY N, for DUR s (repeatable)", NULL},
    {"--height", OPT_DOUBLE, &o->height, "H", "base height target, m (default 1.0)", NULL},
    {"--min-step-y", OPT_DOUBLE, &o->min_step_y, "M", "the swing foot lands at least M to its own side of the stance foot, whatever the planner asks (default 0.12; -1: off, the legs may cross: the model has no self-collision)", &o->seen_min_step_y},
    {"--retarget-accel", OPT_DOUBLE, &o->retarget_accel, "A", "a landing target that moves during the swing adds at most A m/s^2 to the swing foot's planned acceleration (default 20; 0: no limit)", &o->seen_retarget_accel},
    {"--speed-trim", OPT_DOUBLE, &o->speed_trim, "RATE", "latent planner: the integral rate, 1/s, 0..10, of the trim that raises the command by what the policy walks short of it (default 0.5; 0: off, the policy alone; gait/controller.h)", &o->seen_speed_trim},
    {"--speed-trim-settle", OPT_DOUBLE, &o->speed_trim_settle, "S", "latent planner: the trim learns only once the command has held this long, s, 0..30 (default 2: the policy's own lag after a ramp)", &o->seen_speed_trim_settle},
    {"--log", OPT_STRING, &o->log_path, "FILE.csv", "CSV log, one row per planner period (see above)", NULL},
    {"--seed", OPT_INT, &o->seed, "N", "start from the stand keyframe plus normal noise from seed N", &o->seen_seed},
    {"--noise", OPT_DOUBLE, &o->noise, "SIGMA", "with --seed: std of the noise, rad on the 20 driven joints and m/s on the base (default 0.01)", NULL},
    {"--stand", OPT_FLAG, &o->stand, "", "hold the standing pose (no planner, no walking)", NULL},
    {"--latent", OPT_INT, &o->latent_n, "N", "latent size of the latent planner: 2, 4 or 8 (default 2)", NULL},
    {"--policy", OPT_STRING, &o->policy, "NAME", CLI_POLICY_HELP, NULL},
    {"--allow-untrained", OPT_FLAG, &o->allow_untrained, "", "let the latent planner walk on weights marked untrained", NULL},
    {"--model", OPT_STRING, &o->model, "FILE", "the controller's MJCF model (default: models/digit.xml), and the simulated robot's without --plant", NULL},
    {"--video", OPT_STRING, &o->vo.video_path, "FILE", "render offscreen to a video file (.mp4)", NULL},
    {"--fps", OPT_INT, &o->vo.fps, "N", "video frame rate (default 30)", NULL},
    {"--size", OPT_STRING, &size, "WxH", "video size (default 640x480)", NULL},
    {"--viewer", OPT_FLAG, &o->vo.interactive, "", "interactive MuJoCo window (needs a display)", NULL},
  };
  enum { NOWN = sizeof own / sizeof own[0] };
  cli_opt opts[NOWN + WORLD_NOPTS];
  memcpy(opts, own, sizeof own);
  world_opts_table(&o->wo, opts + NOWN);
  rc = cli_parse("sim", USAGE, opts, NOWN + WORLD_NOPTS, ac, av);
  free(av);
  if (rc) return rc;

  if (!strcmp(planner, "alip")) o->kind = GAIT_PLANNER_ALIP;
  else if (!strcmp(planner, "latent")) o->kind = GAIT_PLANNER_LATENT;
  else return cli_usage_error("sim", "--planner: '%s' is not alip or latent", planner);
  if (o->latent_n != 2 && o->latent_n != 4 && o->latent_n != 8) return cli_usage_error("sim", "--latent must be 2, 4 or 8");
  if ((rc = cli_policy_option("sim", o->policy, o->kind == GAIT_PLANNER_LATENT && !o->stand, &o->latent_n))) return rc;
  if (o->seen_duration && !(o->duration > 0 && o->duration <= 3600)) return cli_usage_error("sim", "--duration must be in (0, 3600] s");
  if (o->height != 0 && !(o->height > 0.3 && o->height <= 1.5)) return cli_usage_error("sim", "--height must be in (0.3, 1.5] m");
  if (!(o->noise >= 0 && o->noise <= 0.2)) return cli_usage_error("sim", "--noise must be in [0, 0.2]");
  if (o->seen_min_step_y && !(o->min_step_y >= -1 && o->min_step_y <= 1)) return cli_usage_error("sim", "--min-step-y must be in [-1, 1] m");
  if (o->seen_retarget_accel && !(o->retarget_accel >= 0 && o->retarget_accel <= 1000))
    return cli_usage_error("sim", "--retarget-accel must be in [0, 1000] m/s^2");
  if (o->seen_speed_trim && !(o->speed_trim >= 0 && o->speed_trim <= 10))
    return cli_usage_error("sim", "--speed-trim must be in [0, 10] 1/s");
  if (o->seen_speed_trim_settle && !(o->speed_trim_settle >= 0 && o->speed_trim_settle <= 30))
    return cli_usage_error("sim", "--speed-trim-settle must be in [0, 30] s");
  if (o->seed < 0) return cli_usage_error("sim", "--seed must be >= 0");
  if (!(fabs(o->yaw_rate) <= GAIT_YAW_RATE_MAX))
    return cli_usage_error("sim", "--yaw-rate must be in [-%g, %g] rad/s", GAIT_YAW_RATE_MAX, GAIT_YAW_RATE_MAX);
  if (profile_path && (o->seen_speed || o->seen_lateral || o->seen_yaw_rate))
    return cli_usage_error("sim", "--profile and --speed/--lateral/--yaw-rate exclude each other");
  if (o->stand && (profile_path || o->seen_speed || o->seen_lateral || o->seen_yaw_rate))
    return cli_usage_error("sim", "--stand takes no velocity (--speed, --lateral, --yaw-rate, --profile)");
  if (size && (sscanf(size, "%dx%d", &o->vo.width, &o->vo.height) != 2 || o->vo.width < 16 || o->vo.height < 16))
    return cli_usage_error("sim", "--size: '%s' is not WIDTHxHEIGHT", size);
  if (o->vo.fps < 1 || o->vo.fps > 240) return cli_usage_error("sim", "--fps must be 1..240");
  if ((rc = world_opts_finish("sim", &o->wo))) return rc;

  if (profile_path) {
    if ((rc = load_profile(profile_path, &o->prof))) { free(o->prof.pt); o->prof.pt = NULL; return rc; }
    if (!o->seen_duration) o->duration = o->prof.pt[o->prof.n - 1].t > 0 ? o->prof.pt[o->prof.n - 1].t : 10;
  }
  return CLI_OK;
}

/* --- the run ----------------------------------------------------------------------------------- */

#define RING 256

/* What a run holds and what it measures as it goes. */
typedef struct {
  /* set up once */
  gait_model *gm;
  gait_data *gd;
  gait_plant *plant;
  const gait_config *mc;       /* the controller's configuration, as loaded */
  gait_planner_kind kind;      /* the planner that runs (ALIP when untrained weights fell back) */
  FILE *logf;
  sim_view *view;
  int tty;                     /* stderr is a terminal: live status line */
  double dt;                   /* control tick, s */
  long n, plan_every;          /* ticks to run; ticks per planner period */
  int win;                     /* velocity window, planner periods (two steps) */
  double err_from;             /* the velocity error is averaged from this time on */
  float *tick_us;              /* one per tick: gait_tick's wall time */
  /* the loop's state */
  gait_state s;
  gait_output out;
  double ring_p[RING][2], ring_c[RING][2]; /* base positions and commands at the planner rate */
  int ring_n;
  double vwin[2];              /* the window's average base velocity */
  /* the summary's sums */
  double p_start[2];
  double err_sum, cmd_sum[2], p_err0[2], t_err0;
  long err_n, cmd_cnt, ticks, steps, fallback_ticks, qp_iter_sum;
  double feet_min, feet_sum;
  double trim_max;               /* largest |speed trim| over the run */
  double hd_cmd, hd_sq, hd_max, yaw_prev, yaw_turned, hd_turned; /* heading: commanded, error sums, turn */
  long hd_n;
  int last_stance;
  int fell, fault;
  char fall_msg[160];
} sim_run;

/* The controller's configuration from the options, and the model loaded with it. Without --planner,
 * weights marked untrained make the run fall back to ALIP (with a note). Returns CLI_OK or CLI_USAGE
 * (message printed). */
static int sim_load_controller(const sim_opts *o, const char *path, sim_run *r) {
  char err[600];
  gait_config cfg;
  gait_config_default(&cfg);
  cfg.model_path = path;
  cfg.planner = o->stand ? GAIT_PLANNER_ALIP : o->kind; /* standing runs no planner: no weights needed */
  cfg.latent_n = o->latent_n;
  cfg.policy = o->policy;
  cfg.allow_untrained = o->allow_untrained;
  if (o->height > 0) cfg.height = o->height;
  if (o->seen_min_step_y) cfg.min_step_y = o->min_step_y;
  if (o->seen_retarget_accel) cfg.retarget_accel = o->retarget_accel;
  if (o->seen_speed_trim) cfg.speed_trim_rate = o->speed_trim;
  if (o->seen_speed_trim_settle) cfg.speed_trim_settle = o->speed_trim_settle;
  r->kind = o->kind;
  int rc = gait_model_load(&cfg, &r->gm, err, sizeof err);
  if (rc == GAIT_E_UNTRAINED && !o->seen_planner) {
    /* the default planner only: a latent policy asked for by name refuses */
    fprintf(stderr, "gaitctl sim: note: %s; walking with the ALIP planner instead (--planner latent insists)\n", err);
    r->kind = cfg.planner = GAIT_PLANNER_ALIP;
    rc = gait_model_load(&cfg, &r->gm, err, sizeof err);
  }
  if (rc == GAIT_E_UNTRAINED) {
    fprintf(stderr, "gaitctl sim: %s (pass --allow-untrained to walk on them anyway; --planner alip walks)\n", err);
    return CLI_USAGE;
  }
  if (rc) {
    fprintf(stderr, "gaitctl sim: %s\n", err);
    return CLI_USAGE;
  }
  r->mc = gait_model_config(r->gm);
  return CLI_OK;
}

/* The simulated robot: without --plant and world options a copy of the controller's own model, parsed
 * once; otherwise the --plant MJCF (else the controller's) in the world. Returns CLI_OK, or the exit
 * status after a one-line message. */
static int sim_make_plant(const sim_opts *o, const char *path, sim_run *r) {
  return world_opts_make_plant("sim", &o->wo, path, gait_model_mjmodel(r->gm), &r->plant);
}

/* FILE.csv -> FILE.world.json: the plant and the world beside the log. */
static int sim_write_world(const sim_opts *o, const sim_run *r) {
  const char *lp = o->log_path;
  size_t n = strlen(lp);
  if (n > 4 && !strcmp(lp + n - 4, ".csv")) n -= 4;
  char *path = malloc(n + 12);
  if (!path) return CLI_FAIL;
  memcpy(path, lp, n);
  strcpy(path + n, ".world.json");
  FILE *f = fopen(path, "w");
  if (!f) {
    fprintf(stderr, "gaitctl sim: --log: cannot write '%s': %s\n", path, strerror(errno));
    free(path);
    return CLI_USAGE;
  }
  world_opts_json(f, &o->wo, cli_model_path(o->model), gait_plant_adapted(r->plant));
  fputc('\n', f);
  int bad = fclose(f) != 0;
  if (bad) fprintf(stderr, "gaitctl sim: --log: cannot write '%s'\n", path);
  free(path);
  return bad ? CLI_FAIL : CLI_OK;
}

/* The base yaw of a state's quaternion, rad in (-pi, pi]. */
static double sim_yaw(const double qpos[GAIT_NQ]) {
  const double *q = qpos + 3;
  return atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] * q[2] + q[3] * q[3]));
}

static double sim_wrap(double a) {
  a = fmod(a + SIM_PI, 2 * SIM_PI);
  return a <= 0 ? a + SIM_PI : a - SIM_PI;
}

/* The stand keyframe, plus normal noise on the driven joints and the base's horizontal velocity
 * when seeded. */
static void sim_initial_state(const sim_opts *o, const gait_model *gm, double q0[GAIT_NQ], double v0[GAIT_NV]) {
  gait_stand_pose(gm, q0);
  memset(v0, 0, sizeof(double) * GAIT_NV);
  if (o->seen_seed && o->noise > 0) {
    uint64_t st = 0x6761697463746cull ^ (uint64_t)o->seed;
    for (int i = 0; i < GAIT_NU; i++) q0[GAIT_QPOS_J(gait_motor_joint(i))] += o->noise * gait_rng_normal(&st);
    v0[0] = o->noise * gait_rng_normal(&st);
    v0[1] = o->noise * gait_rng_normal(&st);
  }
}

/* Everything the loop needs, in this order: controller, plant, controller data, log, start state,
 * view, timing. Returns CLI_OK, or the exit status after a one-line message. */
static int sim_setup(const sim_opts *o, sim_run *r) {
  int rc;
  const char *path = cli_model_path(o->model);
  if ((rc = sim_load_controller(o, path, r)) || (rc = sim_make_plant(o, path, r))) return rc;
  if ((rc = gait_data_make(r->gm, &r->gd))) { fprintf(stderr, "gaitctl sim: %s\n", gait_strerror(rc)); return CLI_FAIL; }
  if (o->log_path) {
    if (!(r->logf = fopen(o->log_path, "w"))) {
      fprintf(stderr, "gaitctl sim: --log: cannot write '%s': %s\n", o->log_path, strerror(errno));
      return CLI_USAGE;
    }
    write_header(r->logf);
    if (world_opts_given(&o->wo) && (rc = sim_write_world(o, r))) return rc;
  }

  double q0[GAIT_NQ], v0[GAIT_NV];
  sim_initial_state(o, r->gm, q0, v0);
  if ((rc = gait_plant_reset(r->plant, q0, v0))) { fprintf(stderr, "gaitctl sim: reset: %s\n", gait_strerror(rc)); return CLI_FAIL; }
  memset(&r->out, 0, sizeof r->out);
  gait_plant_state(r->plant, &r->s);
  if ((rc = gait_reset(r->gm, r->gd, &r->s))) { fprintf(stderr, "gaitctl sim: reset: %s\n", gait_strerror(rc)); return CLI_FAIL; }
  if ((o->vo.video_path || o->vo.interactive) && (rc = sim_view_open(&r->view, &o->vo, r->plant))) return rc;

  const gait_config *mc = r->mc;
  r->dt = mc->tick_dt > 0 ? mc->tick_dt : 0.001;
  r->n = lround(o->duration / r->dt);
  r->plan_every = lround(mc->planner_dt / r->dt);
  if (r->plan_every < 1) r->plan_every = 1;
  /* average velocity over two steps (a whole gait cycle, so the lateral sway cancels) */
  const double Tstep = mc->step_duration > 0 ? mc->step_duration : 0.4;
  r->win = (int)lround(2 * Tstep / (r->plan_every * r->dt));
  if (r->win < 1) r->win = 1;
  r->err_from = o->duration - fmin(10.0, 0.5 * o->duration);
  if (r->win > RING - 1) r->win = RING - 1;
  if (!(r->tick_us = malloc(sizeof *r->tick_us * (size_t)(r->n > 0 ? r->n : 1)))) {
    fprintf(stderr, "gaitctl sim: out of memory\n");
    return CLI_FAIL;
  }
  r->tty = isatty(2);
  r->p_start[0] = r->s.qpos[0];
  r->p_start[1] = r->s.qpos[1];
  r->t_err0 = -1;
  r->feet_min = 1e9;
  r->last_stance = -1;
  r->hd_cmd = r->yaw_prev = sim_yaw(r->s.qpos);
  return CLI_OK;
}

static void sim_teardown(sim_run *r) {
  if (r->view) sim_view_close(r->view);
  if (r->logf) fclose(r->logf);
  free(r->tick_us);
  gait_data_free(r->gd);
  gait_model_free(r->gm);
  gait_plant_free(r->plant);
}

/* The command at time t: stand, the profile's, or --speed/--lateral. */
static gait_command sim_command(const sim_opts *o, double t) {
  gait_command cmd = {o->stand ? GAIT_MODE_STAND : GAIT_MODE_WALK, 0, 0, o->height > 0 ? o->height : 0, 0};
  if (!o->stand) {
    if (o->prof.n) {
      double h, wz;
      profile_at(&o->prof, t, &cmd.vx, &cmd.vy, &h, &wz);
      if (o->prof.has_h) cmd.height = h;
      if (o->prof.has_wz) cmd.wz = wz;
    } else {
      cmd.vx = o->speed;
      cmd.vy = o->lateral;
      cmd.wz = o->yaw_rate;
    }
  }
  return cmd;
}

/* The perturbations at time t, applied to the plant: the sum of the pushes acting then (N, world,
 * horizontal) into f. */
static void sim_perturb(const sim_opts *o, gait_plant *plant, double t, double f[2]) {
  f[0] = f[1] = 0;
  for (int i = 0; i < o->npush; i++)
    if (t >= o->push[i].t && t < o->push[i].t + o->push[i].dur) { f[0] += o->push[i].fx; f[1] += o->push[i].fy; }
  gait_plant_set_push(plant, f[0], f[1], 0);
}

/* At each planner instant: the base positions and commands into the ring, the window's average
 * velocity (vwin) and, from err_from on, the velocity error against the command averaged over the
 * same window. Returns whether the window is full (vwin valid). */
static int sim_window(sim_run *r, double t, const gait_command *cmd) {
  const int win = r->win;
  int slot = r->ring_n % (win + 1);
  double cv[2] = {cmd->vx, cmd->vy};  /* the command in the world frame */
  if (r->hd_turned != 0) {
    const double c = cos(r->hd_turned), sn = sin(r->hd_turned);
    cv[0] = c * cmd->vx - sn * cmd->vy;
    cv[1] = sn * cmd->vx + c * cmd->vy;
  }
  r->ring_p[slot][0] = r->s.qpos[0]; r->ring_p[slot][1] = r->s.qpos[1];
  r->ring_c[slot][0] = cv[0]; r->ring_c[slot][1] = cv[1];
  r->ring_n++;
  int have = r->ring_n > win;
  if (have) {
    int old = r->ring_n % (win + 1); /* the oldest of the last win+1 samples */
    double span = win * r->plan_every * r->dt;
    r->vwin[0] = (r->s.qpos[0] - r->ring_p[old][0]) / span;
    r->vwin[1] = (r->s.qpos[1] - r->ring_p[old][1]) / span;
    if (t >= r->err_from) {
      double c[2] = {0, 0};
      for (int i = 0; i <= win; i++) if (i != old) { c[0] += r->ring_c[i][0]; c[1] += r->ring_c[i][1]; }
      c[0] /= win; c[1] /= win;  /* the command averaged over the same window */
      r->err_sum += hypot(r->vwin[0] - c[0], r->vwin[1] - c[1]);
      r->err_n++;
    }
  }
  if (t >= r->err_from) {
    if (r->t_err0 < 0) { r->t_err0 = t; r->p_err0[0] = r->s.qpos[0]; r->p_err0[1] = r->s.qpos[1]; }
  }
  if (r->t_err0 >= 0) { r->cmd_sum[0] += cv[0]; r->cmd_sum[1] += cv[1]; r->cmd_cnt++; }
  return have;
}

/* One --log row (the columns of write_header). */
static void sim_log_row(sim_run *r, double t, const gait_command *cmd, const double f[2], int have) {
  FILE *logf = r->logf;
  const gait_state *s = &r->s;
  const gait_output *out = &r->out;
  fprintf(logf, "%.3f", t);
  for (int i = 0; i < GAIT_NQ; i++) fprintf(logf, ",%.9g", s->qpos[i]);
  for (int i = 0; i < GAIT_NV; i++) fprintf(logf, ",%.9g", s->qvel[i]);
  fprintf(logf, ",%.6g,%.6g,%.6g", cmd->vx, cmd->vy, cmd->height > 0 ? cmd->height : r->mc->height);
  for (int i = 0; i < 4; i++) fprintf(logf, ",%.6g", out->action[i]);
  fprintf(logf, ",%.6g,%.6g,%.6g,%.6g,%d,%.4f,%.6g,%.6g,%d,%d,%.5f,%.6f,%.6g,%.6g\n", out->vbar[0], out->vbar[1],
          have ? r->vwin[0] : 0.0, have ? r->vwin[1] : 0.0, out->stance, out->phase, f[0], f[1], out->qp_iter,
          out->fallback, out->feet_dy, sim_yaw(s->qpos), cmd->wz, out->speed_trim);
}

/* Sets r->fell and the message when the plant has fallen: its true base pose against the ground
 * beneath it (gait_plant_fallen). */
static int sim_fall_check(sim_run *r) {
  const gait_fall fall = gait_plant_fallen(r->plant);
  if (fall == GAIT_UPRIGHT) return 0;
  r->fell = 1;
  gait_state ts;
  gait_plant_true_state(r->plant, &ts);
  const double *qpos = ts.qpos;
  double roll, pitch;
  gait_roll_pitch(qpos + 3, &roll, &pitch);
  if (fall == GAIT_FELL_LOW)
    snprintf(r->fall_msg, sizeof r->fall_msg, "base height %.3f m < %.1f m", qpos[2] - gait_plant_ground_height(r->plant, qpos[0], qpos[1]),
             GAIT_FALL_HEIGHT);
  else
    snprintf(r->fall_msg, sizeof r->fall_msg, "torso %s %.2f rad > %.0f rad", fabs(pitch) > GAIT_FALL_TILT ? "pitch" : "roll",
             fabs(pitch) > GAIT_FALL_TILT ? pitch : roll, GAIT_FALL_TILT);
  return 1;
}

/* Tick k: the command and perturbations, one controller tick (timed), the planner-rate window and
 * log row, one plant step, the fall check, the view and the status line. Returns 0 to go on, 1 when
 * the run ends (fall, fault, viewer closed). */
static int sim_step(const sim_opts *o, sim_run *r, long k) {
  const double t = k * r->dt;
  const gait_command cmd = sim_command(o, t);
  double f[2];
  sim_perturb(o, r->plant, t, f);

  gait_plant_state(r->plant, &r->s);
  const double t0 = gait_clock_s();
  int rc = gait_tick(r->gm, r->gd, &r->s, &cmd, &r->out);
  r->tick_us[r->ticks++] = (float)(1e6 * (gait_clock_s() - t0));
  if (!gait_tick_has_torque(rc)) {
    fprintf(stderr, "%sgaitctl sim: tick at t = %.3f s: %s\n", r->tty ? "\n" : "", t, gait_strerror(rc));
    r->fault = 1;
    return 1;
  }
  const gait_output *out = &r->out;
  if (out->fallback) r->fallback_ticks++;
  r->qp_iter_sum += out->qp_iter;
  r->feet_min = fmin(r->feet_min, out->feet_dy);
  r->feet_sum += out->feet_dy;
  r->trim_max = fmax(r->trim_max, fabs(out->speed_trim));
  if (r->last_stance >= 0 && out->stance != r->last_stance) r->steps++;
  r->last_stance = out->stance;
  if (!o->stand) {  /* the commanded heading turns from the second tick on, as the controller's */
    const double yaw = sim_yaw(r->s.qpos), dyaw = sim_wrap(yaw - r->yaw_prev);
    if (k > 0) { r->hd_cmd += cmd.wz * r->dt; r->hd_turned += cmd.wz * r->dt; }
    r->yaw_turned += dyaw;
    r->yaw_prev = yaw;
    const double e = sim_wrap(yaw - r->hd_cmd);
    r->hd_sq += e * e;
    r->hd_max = fmax(r->hd_max, fabs(e));
    r->hd_n++;
  }

  if (k % r->plan_every == 0) {
    const int have = sim_window(r, t, &cmd);
    if (r->logf) sim_log_row(r, t, &cmd, f, have);
  }

  gait_plant_set_torque(r->plant, out->tau);
  if (gait_plant_step(r->plant, r->dt)) {
    fprintf(stderr, "%sgaitctl sim: the simulation diverged at t = %.3f s\n", r->tty ? "\n" : "", t);
    r->fault = 1;
    return 1;
  }
  gait_plant_state(r->plant, &r->s);
  if (sim_fall_check(r)) return 1;
  if (r->view) {
    sim_view_overlay ov;
    memset(&ov, 0, sizeof ov);
    ov.t = gait_plant_time(r->plant);
    ov.cmd_v[0] = cmd.vx; ov.cmd_v[1] = cmd.vy;
    ov.vbar[0] = r->vwin[0]; ov.vbar[1] = r->vwin[1];
    ov.push[0] = f[0]; ov.push[1] = f[1]; ov.push[2] = 0;
    if (sim_view_frame(r->view, r->plant, &ov)) return 1;
  }
  if (r->tty && k % 100 == 0)
    fprintf(stderr, "\rt %6.2f s  cmd (%5.2f, %5.2f)  vbar (%5.2f, %5.2f) m/s  steps %4ld  tick %6.1f us  QP it %3d ",
            t, cmd.vx, cmd.vy, r->vwin[0], r->vwin[1], r->steps, r->tick_us[r->ticks - 1], out->qp_iter);
  return 0;
}

/* The latent policy's command envelope and the planner steps whose command it clamped (gait/latent.h). */
static void print_envelope(const gait_net *pol, long clamps) {
  const gait_cmd_envelope *e = &pol->envelope;
  if (!e->known) { printf("commands: %s records no envelope: not clamped\n", pol->name); return; }
  printf("commands: %s envelope vx %g..%g, vy %g..%g m/s (height %g..%g m, not clamped); clamped at %ld planner "
         "steps\n", pol->name, e->lo[GAIT_CMD_VX], e->hi[GAIT_CMD_VX], e->lo[GAIT_CMD_VY], e->hi[GAIT_CMD_VY],
         e->lo[GAIT_CMD_HEIGHT], e->hi[GAIT_CMD_HEIGHT], clamps);
}

/* The summary on stdout (and a fall on stderr). Returns the exit status. */
static int sim_report(const sim_opts *o, sim_run *r, double wall) {
  const double tsim = gait_plant_time(r->plant);
  gait_plant_state(r->plant, &r->s);
  const gait_state *s = &r->s;
  const gait_output *out = &r->out;
  const long ticks = r->ticks;
  double dx = s->qpos[0] - r->p_start[0], dy = s->qpos[1] - r->p_start[1];
  long fallbacks = out->fallbacks > r->fallback_ticks ? out->fallbacks : r->fallback_ticks;
  printf("sim: %s, %.3f s simulated in %.2f s wall (%.2fx real time)\n",
         o->stand ? "standing" : (r->kind == GAIT_PLANNER_ALIP ? "ALIP planner" : "latent planner"), tsim, wall,
         wall > 0 ? tsim / wall : 0.0);
  if (world_opts_given(&o->wo)) {
    char wdesc[2048];
    world_opts_format(&o->wo, wdesc, sizeof wdesc);
    printf("world: %s%s\n", wdesc, gait_plant_adapted(r->plant) ? " (the plant through the adapter)" : "");
  }
  printf("distance: %.3f m (x %.3f, y %.3f), %ld steps\n", hypot(dx, dy), dx, dy, r->steps);
  if (r->err_n > 0 && r->t_err0 >= 0) {
    double span = tsim - r->t_err0;
    long nc = r->cmd_cnt > 0 ? r->cmd_cnt : 1;
    printf("velocity error: %.4f m/s (mean |vwin - v^d| from t = %.2f s); commanded mean (%.3f, %.3f), "
           "measured mean (%.3f, %.3f) m/s\n",
           r->err_sum / r->err_n, r->t_err0, r->cmd_sum[0] / nc, r->cmd_sum[1] / nc,
           span > 0 ? (s->qpos[0] - r->p_err0[0]) / span : 0.0, span > 0 ? (s->qpos[1] - r->p_err0[1]) / span : 0.0);
  } else {
    printf("velocity error: n/a (the run ended before t = %.2f s)\n", r->err_from);
  }
  if (r->hd_n > 0)
    printf("heading error: %.4f rad RMS, max %.4f rad (base yaw minus the commanded heading); turned %.3f rad, "
           "commanded %.3f rad\n",
           sqrt(r->hd_sq / (double)r->hd_n), r->hd_max, r->yaw_turned, r->hd_turned);
  printf("falls: %d  QP fallbacks: %ld ticks  QP iterations: %.1f mean\n", r->fell, fallbacks,
         ticks ? (double)r->qp_iter_sum / ticks : 0.0);
  printf("feet: lateral sole-centre distance min %.3f m (mean %.3f m); landing targets clamped: %ld; "
         "retargets limited: %ld\n",
         ticks ? r->feet_min : 0.0, ticks ? r->feet_sum / ticks : 0.0, out->target_clamps, out->retarget_limits);
  const gait_net *pol;
  if (!o->stand && r->kind == GAIT_PLANNER_LATENT &&
      !(o->policy ? gait_net_find_name(o->policy, &pol) : gait_net_find(GAIT_NET_POLICY, o->latent_n, &pol)))
    print_envelope(pol, out->cmd_clamps);
  if (!o->stand && r->kind == GAIT_PLANNER_LATENT) {
    if (r->mc->speed_trim_rate > 0)
      printf("speed trim: %+.3f m/s on the forward command at the end, |trim| at most %.3f; rate %g 1/s "
             "(--speed-trim), learning %g s after the command settles (--speed-trim-settle)\n", out->speed_trim,
             r->trim_max, r->mc->speed_trim_rate, r->mc->speed_trim_settle);
    else
      printf("speed trim: off (--speed-trim 0): the policy alone\n");
  }
  if (ticks > 0) {
    float *tick_us = r->tick_us;
    qsort(tick_us, (size_t)ticks, sizeof *tick_us, cmp_float);
    long i99 = (long)ceil(0.99 * ticks) - 1;
    printf("tick: median %.1f us  p99 %.1f us  max %.1f us  (%ld ticks of gait_tick)\n", tick_us[ticks / 2],
           tick_us[i99 < 0 ? 0 : i99], tick_us[ticks - 1], ticks);
  }
  int exit_rc = CLI_OK;
  if (r->fell) {
    printf("result: FELL at t = %.3f s (%s)\n", tsim, r->fall_msg);
    fprintf(stderr, "gaitctl sim: fell at t = %.3f s: %s\n", tsim, r->fall_msg);
    exit_rc = CLI_FAIL;
  } else if (r->fault) {
    printf("result: FAILED at t = %.3f s\n", tsim);
    exit_rc = CLI_FAIL;
  } else {
    printf("result: %s %.2f s\n", o->stand ? "stood" : "walked", tsim);
  }
  if (r->logf && fflush(r->logf)) { fprintf(stderr, "gaitctl sim: --log: write failed\n"); exit_rc = CLI_FAIL; }
  return exit_rc;
}

/* --- the command ------------------------------------------------------------------------------- */

int cmd_sim(int argc, char **argv) {
  for (int i = 0; i < argc; i++)  /* the robot-on-the-bus mode has options of its own */
    if (!strcmp(argv[i], "--lcm")) return cmd_sim_lcm(argc, argv);

  sim_opts o;
  int rc = sim_parse(argc, argv, &o);
  if (rc) { free(o.prof.pt); return rc < 0 ? CLI_OK : rc; }

  sim_run r;
  memset(&r, 0, sizeof r);
  if (!(rc = sim_setup(&o, &r))) {
    const double wall0 = gait_clock_s();
    for (long k = 0; k < r.n; k++)
      if (sim_step(&o, &r, k)) break;
    const double wall = gait_clock_s() - wall0;
    if (r.tty) fprintf(stderr, "\n");
    rc = sim_report(&o, &r, wall);
  }
  sim_teardown(&r);
  free(o.prof.pt);
  return rc;
}
