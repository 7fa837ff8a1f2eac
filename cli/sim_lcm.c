/* gaitctl sim --lcm: the simulated robot on the LCM bus. Steps the MuJoCo plant in real time at
 * 1 kHz on absolute deadlines, publishes its state every step, applies the motor commands it
 * received (after an optional one-way delay, timed from the kernel's receive stamp) with
 * motor-side PD, and holds the last one for --hold-ms before damping on its own, as Digit's
 * Low-level API does. Physics starts with the first motor command. */
#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/select.h>
#include <lcm/lcm.h>
#include <mujoco/mujoco.h>
#include "cli.h"
#include "lcm_loop.h"
#include "gait/plant.h"
#include "lcm_rt.h"
#include "world_opts.h"

#define RING 4096   /* published states remembered for the round-trip time */
#define QUEUE 512   /* motor commands in flight through the delay line */
#define NLATE 16    /* wake-up lateness histogram, 1 ms bins */

#define SIM_PI 3.14159265358979323846

static const char *USAGE =
  "--lcm [--url URL] [--duration S] [--delay-ms D] [--hold-ms H] [--speed VX] [--yaw-rate WZ]\n"
  "       [--stand] [options]\n"
  "       [--plant FILE] [world options]\n"
  "\nPlays the robot for `gaitctl lcm`: publishes the MuJoCo state on the state channel at 1 kHz in real\n"
  "time (absolute deadlines; a step that wakes 1 ms or more late counts as an overrun) and applies the\n"
  "libgait.motor_command_t it receives, tau + kp (q_target - q) + kd (qd_target - qd) with its own joint\n"
  "readings, --delay-ms after the kernel received it. Without a fresh command for --hold-ms it damps on\n"
  "its own until the next one comes. Physics starts when the first motor command arrives. --speed,\n"
  "--yaw-rate or --stand also publish operator commands at --command-hz. --lockstep steps as soon as the answer to\n"
  "the last state arrived instead of in real time: the same loop on a machine too loaded for 1 kHz.\n"
  "--max-rtf R bounds it to R times real time, for listeners outside the loop (lcm-logger) that must\n"
  "keep up. The real-time options apply before LCM starts; each exits with status 2 when refused.\n"
  "The motor-side PD reads the joints as the robot's encoders report them (the world's encoder noise,\n"
  "bias and offsets included); the damping gains come from the motor limits of --model.\n\n" WORLD_OPTS_HELP;

typedef struct {
  double arrival;   /* monotonic s, from the kernel's receive stamp */
  libgait_motor_command_t mc;
} queued;

typedef struct {
  lcm_t *lc;
  int64_t rt_off_us;  /* CLOCK_REALTIME - monotonic */
  int64_t ring_utime[RING];
  double ring_t[RING];
  queued *q;
  int q_head, q_len;
  long received, bad, answers, damp_cmds, dropped;
  int64_t last_answered;  /* state_utime of the latest answer */
  double *rtt;
  long rtt_n, rtt_cap;
  libgait_motor_command_t tmp;
} sim_bus;

typedef struct {
  const char *url, *model, *json, *state_ch, *motor_ch, *command_ch;
  int stand, speed_seen, wz_seen, walk, quiet, lockstep;  /* walk: --speed or --yaw-rate given */
  double duration, delay_ms, hold_ms, wait_s, vx, vy, wz, height, command_hz, max_rtf;
  lcm_rt_opts rt;
  world_opts wo;      /* --plant and the world (cli/world_opts.h) */
} sim_args;

typedef struct {
  gait_plant *plant;
  lcm_limits lim;
  sim_bus bus;
  lcm_subscription_t *sub;
  /* the run */
  libgait_motor_command_t cur;
  double cur_arrival;
  long k, cur_k;
  int have_cmd, damping, fell, started;
  int64_t first_step_utime;   /* the first state published once physics runs */
  long hold_timeouts, damp_ticks, overruns, published, lock_missed;
  long late_hist[NLATE];
  double late_max_us;
  double z_min, z_max, fall_time, t_first, x0, y0, t0_wall, wall;
  double yaw_prev, turned;    /* the base yaw at the last step, and the yaw turned since the start (unwrapped) */
  int64_t t0_ns;              /* the real-time schedule: step k is due at t0_ns + (k + 1) ms */
  double pace_t0;             /* the --max-rtf clock, from the first lockstep step */
} sim_run;

static volatile sig_atomic_t got_signal;
static void on_signal(int sig) { got_signal = sig; }

static void on_motor(const lcm_recv_buf_t *rb, const char *ch, void *user) {
  (void)ch;
  sim_bus *b = user;
  double now = gait_clock_s();
  double arrival = rb->recv_utime > 0 ? 1e-6 * (double)(rb->recv_utime - b->rt_off_us) : now;
  if (!(arrival <= now)) arrival = now;
  b->received++;
  int n = libgait_motor_command_t_decode(rb->data, 0, (int)rb->data_size, &b->tmp);
  int ok = n == (int)rb->data_size;
  for (int i = 0; ok && i < GAIT_NU; i++)
    ok = isfinite(b->tmp.tau[i]) && isfinite(b->tmp.q_target[i]) && isfinite(b->tmp.qd_target[i]) &&
         isfinite(b->tmp.kp[i]) && isfinite(b->tmp.kd[i]);
  if (!ok) { b->bad++; return; }
  if (b->tmp.mode == LIBGAIT_COMMAND_T_MODE_DAMP) b->damp_cmds++;
  int64_t su = b->tmp.state_utime;
  if (su > 0) {
    int idx = (int)((su / 1000) % RING);
    if (b->ring_utime[idx] == su) {
      b->answers++;
      b->last_answered = su;
      if (b->rtt_n < b->rtt_cap) b->rtt[b->rtt_n++] = arrival - b->ring_t[idx];
    }
  }
  if (b->q_len == QUEUE) { b->q_head = (b->q_head + 1) % QUEUE; b->q_len--; b->dropped++; }
  queued *e = &b->q[(b->q_head + b->q_len) % QUEUE];
  e->arrival = arrival;
  e->mc = b->tmp;
  b->q_len++;
}

static int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

/* --- parse --- */
static int parse(int argc, char **argv, sim_args *a) {
  int lcm_flag = 0;
  const lcm_rt_opts rt0 = LCM_RT_OPTS_DEFAULT;
  memset(a, 0, sizeof *a);
  a->rt = rt0;
  a->url = LCM_LOOP_DEFAULT_URL;
  a->state_ch = "GAIT_STATE";
  a->motor_ch = "GAIT_MOTOR";
  a->command_ch = "GAIT_COMMAND";
  a->duration = 10;
  a->hold_ms = 50;
  a->wait_s = 10;
  a->command_hz = 10;
  world_opts_init(&a->wo);
  const cli_opt own[] = {
    {"--lcm", OPT_FLAG, &lcm_flag, "", "be the robot on the LCM bus (this mode)", NULL},
    {"--url", OPT_STRING, &a->url, "URL", "LCM URL (default " LCM_LOOP_DEFAULT_URL ")", NULL},
    {"--duration", OPT_DOUBLE, &a->duration, "S", "simulated seconds once physics starts (default 10)", NULL},
    {"--delay-ms", OPT_DOUBLE, &a->delay_ms, "D", "one-way delay applied to received motor commands (default 0)", NULL},
    {"--hold-ms", OPT_DOUBLE, &a->hold_ms, "H", "hold the last motor command this long, then damp (default 50, as Digit's Low-level API)", NULL},
    {"--wait-s", OPT_DOUBLE, &a->wait_s, "S", "give up when no motor command came after S wall seconds (default 10)", NULL},
    {"--speed", OPT_DOUBLE, &a->vx, "VX", "publish WALK commands at this forward speed, m/s", &a->speed_seen},
    {"--vy", OPT_DOUBLE, &a->vy, "VY", "lateral speed of the WALK commands, m/s", NULL},
    {"--yaw-rate", OPT_DOUBLE, &a->wz, "WZ", "publish WALK commands with this yaw rate, rad/s, |WZ| <= 1 (with --speed, or alone: turning in place)", &a->wz_seen},
    {"--stand", OPT_FLAG, &a->stand, "", "publish STAND commands", NULL},
    {"--height", OPT_DOUBLE, &a->height, "H", "base height in the published commands, m (default: controller's)", NULL},
    {"--command-hz", OPT_DOUBLE, &a->command_hz, "HZ", "rate of the published commands (default 10)", NULL},
    {"--state-channel", OPT_STRING, &a->state_ch, "CH", "state out (default GAIT_STATE)", NULL},
    {"--motor-channel", OPT_STRING, &a->motor_ch, "CH", "motor commands in (default GAIT_MOTOR)", NULL},
    {"--command-channel", OPT_STRING, &a->command_ch, "CH", "operator commands out (default GAIT_COMMAND)", NULL},
    {"--model", OPT_STRING, &a->model, "FILE", "the robot's MJCF without --plant, and the motor limits of its damping (default: models/digit.xml)", NULL},
    {"--lockstep", OPT_FLAG, &a->lockstep, "", "step when the answer to the last state came (or after 1 s), not in real time", NULL},
    {"--max-rtf", OPT_DOUBLE, &a->max_rtf, "R", "with --lockstep: run no faster than R times real time (default 0: as fast as the answers come)", NULL},
    LCM_RT_CLI_OPTS(a->rt),
    {"--json", OPT_STRING, &a->json, "FILE", "write the summary as JSON", NULL},
    {"--quiet", OPT_FLAG, &a->quiet, "", "no progress line", NULL},
  };
  enum { NOWN = sizeof own / sizeof own[0] };
  cli_opt opts[NOWN + WORLD_NOPTS];
  memcpy(opts, own, sizeof own);
  world_opts_table(&a->wo, opts + NOWN);
  int rc = cli_parse("sim", USAGE, opts, NOWN + WORLD_NOPTS, argc, argv);
  if (rc) return rc < 0 ? -1 : rc;
  if ((rc = world_opts_finish("sim", &a->wo))) return rc;
  if (!(a->duration > 0 && a->duration <= 1e6)) return cli_usage_error("sim", "--duration must be in (0, 1e6]");
  if (!(a->delay_ms >= 0 && a->delay_ms <= 1000)) return cli_usage_error("sim", "--delay-ms must be in [0, 1000]");
  if (!(a->hold_ms > 0 && a->hold_ms <= 1e4)) return cli_usage_error("sim", "--hold-ms must be in (0, 10000]");
  if (!(a->wait_s > 0 && a->wait_s <= 1e4)) return cli_usage_error("sim", "--wait-s must be in (0, 10000]");
  if (a->stand && (a->speed_seen || a->wz_seen)) return cli_usage_error("sim", "--stand and --speed/--yaw-rate exclude each other");
  a->walk = a->speed_seen || a->wz_seen;
  if (a->lockstep && a->delay_ms > 0) return cli_usage_error("sim", "--lockstep and --delay-ms exclude each other");
  if (!(a->max_rtf >= 0 && a->max_rtf <= 1000)) return cli_usage_error("sim", "--max-rtf must be in [0, 1000]");
  if (a->max_rtf > 0 && !a->lockstep) return cli_usage_error("sim", "--max-rtf needs --lockstep (without it the robot runs in real time)");
  if (!(a->command_hz > 0 && a->command_hz <= 1000)) return cli_usage_error("sim", "--command-hz must be in (0, 1000]");
  char why[160];
  if ((a->stand || a->walk) &&
      lcm_loop_check_command(a->stand ? LIBGAIT_COMMAND_T_MODE_STAND : LIBGAIT_COMMAND_T_MODE_WALK, a->vx, a->vy, a->height,
                             a->wz, why, sizeof why))
    return cli_usage_error("sim", "the operator command: %s", why);
  return lcm_rt_check("sim", &a->rt);
}

/* --- set up: plant, limits, real-time discipline, bus --- */
static int setup(const sim_args *a, sim_run *r) {
  const char *path = cli_model_path(a->model);
  char err[600] = "";
  int rc = world_opts_make_plant("sim", &a->wo, path, NULL, &r->plant);
  if (rc) return rc;
  /* the motor limits: the plant's own, unless it goes through the adapter (its actuators are not
   * Digit's 20 joint-side motors); then --model's */
  mjModel *lm = NULL;
  if (gait_plant_adapted(r->plant)) rc = gait_mjcf_parse(path, NULL, &lm, err, sizeof err);
  if (!rc) rc = lcm_limits_from_mj(lm ? lm : gait_plant_mjmodel(r->plant), &r->lim, err, sizeof err);
  mj_deleteModel(lm);
  if (rc) {
    fprintf(stderr, "gaitctl sim: %s\n", err);
    return CLI_USAGE;
  }
  sim_bus *b = &r->bus;
  b->q = calloc(QUEUE, sizeof *b->q);
  b->rtt_cap = (long)((a->duration + a->wait_s) * 1000) + 1000;
  b->rtt = malloc((size_t)b->rtt_cap * sizeof *b->rtt);
  if (!b->q || !b->rtt) { fprintf(stderr, "gaitctl sim: out of memory\n"); return CLI_FAIL; }
  /* before lcm_create: LCM's receive thread inherits the policy and the affinity */
  rc = lcm_rt_apply("sim", &a->rt);
  if (rc) return rc;
  b->lc = lcm_create(a->url);
  if (!b->lc) {
    fprintf(stderr, "gaitctl sim: cannot open LCM (for multicast on lo: ip route add 224.0.0.0/4 dev lo)\n");
    return CLI_FAIL;
  }
  b->rt_off_us = lcm_rt_realtime_offset_us();
  r->sub = lcm_subscribe(b->lc, a->motor_ch, on_motor, b);
  if (!r->sub) { fprintf(stderr, "gaitctl sim: cannot subscribe to %s\n", a->motor_ch); return CLI_FAIL; }
  lcm_subscription_set_queue_capacity(r->sub, 200);
  lcm_rt_udp_watch();
  lcm_rt_catch_signals(on_signal);
  r->first_step_utime = -1;
  r->z_min = 1e9;
  r->z_max = -1e9;
  r->fall_time = -1;
  r->t_first = -1;
  r->pace_t0 = -1;
  gait_state s;
  gait_plant_true_state(r->plant, &s);
  r->x0 = s.qpos[0];
  r->y0 = s.qpos[1];
  r->yaw_prev = atan2(2 * (s.qpos[3] * s.qpos[6] + s.qpos[4] * s.qpos[5]), 1 - 2 * (s.qpos[5] * s.qpos[5] + s.qpos[6] * s.qpos[6]));
  return CLI_OK;
}

static void teardown(sim_run *r) {
  if (r->bus.lc) {
    if (r->sub) lcm_unsubscribe(r->bus.lc, r->sub);
    lcm_destroy(r->bus.lc);
  }
  lcm_rt_release();
  free(r->bus.q);
  free(r->bus.rtt);
  gait_plant_free(r->plant);
}

/* --- the loop --- */
static void publish_operator(const sim_args *a, sim_run *r, uint8_t *tx, int txlen) {
  libgait_command_t c = {0};
  c.utime = (int64_t)(1e6 * (gait_clock_s() - r->t0_wall));
  c.mode = a->stand ? LIBGAIT_COMMAND_T_MODE_STAND : LIBGAIT_COMMAND_T_MODE_WALK;
  c.v_x = a->vx;
  c.v_y = a->vy;
  c.height = a->height;
  c.yaw_rate = a->stand ? 0.0 : a->wz;
  int n = libgait_command_t_encode(tx, 0, txlen, &c);
  if (n > 0) lcm_publish(r->bus.lc, a->command_ch, tx, (unsigned)n);
}

static int64_t publish_state(const sim_args *a, sim_run *r, uint8_t *tx, int txlen) {
  gait_state s;
  libgait_state_t ls;
  gait_plant_state(r->plant, &s);
  s.utime = (int64_t)(r->k + 1) * 1000;   /* the robot's clock runs from the start, physics or not */
  lcm_state_from_gait(&s, &ls);
  int n = libgait_state_t_encode(tx, 0, txlen, &ls);
  int idx = (int)((r->k + 1) % RING);
  r->bus.ring_utime[idx] = ls.utime;
  r->bus.ring_t[idx] = gait_clock_s();
  if (n > 0 && lcm_publish(r->bus.lc, a->state_ch, tx, (unsigned)n) == 0) r->published++;
  if (r->started && r->first_step_utime < 0) r->first_step_utime = ls.utime;
  return ls.utime;
}

static void drain(sim_run *r) {
  int fd = lcm_get_fileno(r->bus.lc);
  r->bus.rt_off_us = lcm_rt_realtime_offset_us();
  for (int k = 0; k < 10000; k++) {
    struct timeval zero = {0, 0};
    fd_set fds;
    FD_ZERO(&fds);
    FD_SET(fd, &fds);
    if (select(fd + 1, &fds, NULL, NULL, &zero) <= 0) break;
    lcm_handle(r->bus.lc);
  }
}

/* Real time: sleep to the step's absolute deadline, then take what arrived. Lockstep: wait for
 * the answer to `utime`. Returns the time the step runs at. */
static double wait_step(const sim_args *a, sim_run *r, int64_t utime) {
  if (a->lockstep && r->started) {
    double give_up = gait_clock_s() + 1.0;
    while (r->bus.last_answered != utime && gait_clock_s() < give_up && !got_signal) lcm_handle_timeout(r->bus.lc, 10);
    if (r->bus.last_answered != utime) r->lock_missed++;
    drain(r);
    double now = gait_clock_s();
    /* --max-rtf: a subscriber that only listens (a logger) need not keep up with an unbounded rate */
    if (a->max_rtf > 0) {
      if (r->pace_t0 < 0) r->pace_t0 = now - (double)(r->k + 1) * 1e-3 / a->max_rtf;
      double paced = r->pace_t0 + (double)(r->k + 1) * 1e-3 / a->max_rtf;
      if (paced > now) lcm_rt_sleep_until((int64_t)(paced * 1e9), &got_signal);
      drain(r);
      now = gait_clock_s();
    }
    return now;
  }
  int64_t deadline = r->t0_ns + (int64_t)(r->k + 1) * 1000000;
  lcm_rt_sleep_until(deadline, &got_signal);
  drain(r);
  int64_t now_ns = gait_clock_ns();
  double late_us = 1e-3 * (double)(now_ns - deadline);
  if (r->started) {
    int bin = (int)(late_us / 1000);
    r->late_hist[bin < 0 ? 0 : bin >= NLATE ? NLATE - 1 : bin]++;
    if (late_us > r->late_max_us) r->late_max_us = late_us;
  }
  if (late_us >= 1000) {  /* a whole period missed: count it, restart the schedule from now */
    if (r->started) r->overruns++;
    r->t0_ns = now_ns - (int64_t)(r->k + 1) * 1000000;
  }
  return 1e-9 * (double)now_ns;
}

/* The delay line: commands become current --delay-ms after they arrived. */
static void take_commands(const sim_args *a, sim_run *r, double now) {
  sim_bus *b = &r->bus;
  while (b->q_len > 0 && b->q[b->q_head].arrival + 1e-3 * a->delay_ms <= now) {
    r->cur = b->q[b->q_head].mc;
    r->cur_arrival = b->q[b->q_head].arrival;
    r->cur_k = r->k;
    b->q_head = (b->q_head + 1) % QUEUE;
    b->q_len--;
    r->have_cmd = 1;
  }
}

/* Motor-side PD on the joints as the encoders report them, or damping once the command is stale. */
static void apply_motors(const sim_args *a, sim_run *r, double now) {
  /* lockstep holds for --hold-ms of simulated time, real time for wall time */
  int stale = a->lockstep ? (double)(r->k - r->cur_k) > a->hold_ms : now - r->cur_arrival > 1e-3 * (a->hold_ms + a->delay_ms);
  if (stale && !r->damping) r->hold_timeouts++;
  r->damping = stale;
  double tau[GAIT_NU];
  const libgait_motor_command_t *c = &r->cur;
  gait_state s;
  gait_plant_state(r->plant, &s);
  for (int i = 0; i < GAIT_NU; i++) {
    const int j = gait_motor_joint(i);
    const double q = s.qpos[GAIT_QPOS_J(j)], qd = s.qvel[GAIT_QVEL_J(j)];
    tau[i] = stale ? -r->lim.kd_damp[i] * qd : c->tau[i] + c->kp[i] * (c->q_target[i] - q) + c->kd[i] * (c->qd_target[i] - qd);
  }
  if (stale) r->damp_ticks++;
  gait_plant_set_torque(r->plant, tau);
}

static void loop(const sim_args *a, sim_run *r) {
  static uint8_t tx[2048];
  const long cmd_every = lround(1000.0 / a->command_hz) > 0 ? lround(1000.0 / a->command_hz) : 1;
  r->t0_wall = gait_clock_s();
  r->t0_ns = gait_clock_ns();
  if (!a->quiet)
    fprintf(stderr, "gaitctl sim --lcm: %s, state on %s, motor commands from %s%s\n", a->url, a->state_ch, a->motor_ch,
            (a->stand || a->walk) ? ", publishing operator commands" : "");
  while (!got_signal) {
    /* operator commands, before the state so the first tick already sees one */
    if ((a->stand || a->walk) && r->k % cmd_every == 0) publish_operator(a, r, tx, sizeof tx);
    int64_t utime = publish_state(a, r, tx, sizeof tx);
    double now = wait_step(a, r, utime);
    take_commands(a, r, now);
    if (r->have_cmd && !r->started) { r->started = 1; r->t_first = now - r->t0_wall; }
    if (!r->started) {
      if (now - r->t0_wall > a->wait_s) break;
      r->k++;
      continue;
    }
    apply_motors(a, r, now);
    if (gait_plant_step(r->plant, 1e-3)) {
      fprintf(stderr, "gaitctl sim: simulation diverged\n");
      r->fell = 1;
      r->fall_time = gait_plant_time(r->plant);
      break;
    }
    gait_state s;
    gait_plant_true_state(r->plant, &s);
    double z = s.qpos[2];
    if (z < r->z_min) r->z_min = z;
    if (z > r->z_max) r->z_max = z;
    {
      const double *q = s.qpos + 3, yaw = atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] * q[2] + q[3] * q[3]));
      double d = yaw - r->yaw_prev;
      d -= 2 * SIM_PI * floor((d + SIM_PI) / (2 * SIM_PI));
      r->turned += d;
      r->yaw_prev = yaw;
    }
    if (gait_plant_fallen(r->plant) != GAIT_UPRIGHT) { r->fell = 1; r->fall_time = gait_plant_time(r->plant); break; }
    if (!a->quiet && r->k % 500 == 0)
      fprintf(stderr, "\rt %6.2f s  x %+.3f m  z %.3f m  answers %ld/%ld ", gait_plant_time(r->plant), s.qpos[0] - r->x0,
              z, r->bus.answers, r->published);
    r->k++;
    if (gait_plant_time(r->plant) >= a->duration - 1e-9) break;
  }
  /* the last answers in flight */
  double t_end = gait_clock_s() + 0.005;
  while (gait_clock_s() < t_end) lcm_handle_timeout(r->bus.lc, 1);
  r->wall = gait_clock_s() - r->t0_wall;
  if (!a->quiet) fprintf(stderr, "\n");
}

/* --- report --- */
static int report(const sim_args *a, sim_run *r) {
  sim_bus *b = &r->bus;
  gait_state s;
  gait_plant_true_state(r->plant, &s);
  double sim_t = gait_plant_time(r->plant);
  double dx = s.qpos[0] - r->x0, dy = s.qpos[1] - r->y0;
  double med = NAN, p99 = NAN, mx = NAN;
  if (b->rtt_n > 0) {
    qsort(b->rtt, (size_t)b->rtt_n, sizeof *b->rtt, cmp_double);
    med = 1e6 * b->rtt[b->rtt_n / 2];
    p99 = 1e6 * b->rtt[(long)floor(0.99 * (double)(b->rtt_n - 1))];
    mx = 1e6 * b->rtt[b->rtt_n - 1];
  }
  long udp_drops = lcm_rt_udp_drops();
  double z0 = r->started ? r->z_min : s.qpos[2], z1 = r->started ? r->z_max : s.qpos[2];
  const char *verdict = !r->started ? "NO CONTROLLER (no motor command received)" : (r->fell ? "FELL" : "stayed up");
  printf("sim --lcm: %.2f s simulated in %.2f s wall, walked %+.3f m (x) %+.3f m (y), turned %+.3f rad, base height "
         "%.3f..%.3f m, %s\n",
         sim_t, r->wall, dx, dy, r->turned, z0, z1, verdict);
  printf("  states published %ld, motor commands %ld (answers %ld, damping %ld, bad %ld, dropped %ld), hold timeouts %ld"
         " (%ld ticks damped), overruns %ld (wake-up >= 1 ms late; latest %.0f us), udp drops %ld, round trip median %.0f us"
         " p99 %.0f us max %.0f us%s\n",
         r->published, b->received, b->answers, b->damp_cmds, b->bad, b->dropped, r->hold_timeouts, r->damp_ticks, r->overruns,
         r->late_max_us, udp_drops, med, p99, mx, a->lockstep ? " (lockstep)" : "");
  if (a->lockstep && r->lock_missed) printf("  lockstep: %ld states without an answer within 1 s\n", r->lock_missed);
  if (world_opts_given(&a->wo)) {
    char wdesc[2048];
    world_opts_format(&a->wo, wdesc, sizeof wdesc);
    printf("  world: %s%s\n", wdesc, gait_plant_adapted(r->plant) ? " (the plant through the adapter)" : "");
  }
  if (!a->json) return CLI_OK;
  FILE *f = fopen(a->json, "w");
  if (!f) { fprintf(stderr, "gaitctl sim: cannot write %s\n", a->json); return CLI_FAIL; }
  fprintf(f,
          "{\"started\": %s, \"first_command_wall_s\": %.4f, \"sim_time\": %.4f, \"wall_time\": %.4f, \"dx\": %.6f, "
          "\"dy\": %.6f, \"turned\": %.6f, \"z_min\": %.6f, \"z_max\": %.6f, \"fell\": %s, \"fall_time\": %.4f, \"states_published\": %ld, "
          "\"motor_received\": %ld, \"motor_answers\": %ld, \"motor_damping\": %ld, \"motor_bad\": %ld, "
          "\"motor_dropped\": %ld, \"hold_timeouts\": %ld, \"damp_ticks\": %ld, \"overruns\": %ld, \"late_max_us\": %.1f, "
          "\"late_hist_ms\": [",
          r->started ? "true" : "false", r->t_first, sim_t, r->wall, dx, dy, r->turned, z0, z1, r->fell ? "true" : "false", r->fall_time,
          r->published, b->received, b->answers, b->damp_cmds, b->bad, b->dropped, r->hold_timeouts, r->damp_ticks,
          r->overruns, r->late_max_us);
  for (int i = 0; i < NLATE; i++) fprintf(f, "%s%ld", i ? ", " : "", r->late_hist[i]);
  fprintf(f,
          "], \"udp_drops\": %ld, \"rtt_n\": %ld, \"rtt_median_us\": %.3f, \"rtt_p99_us\": %.3f, \"rtt_max_us\": %.3f, "
          "\"delay_ms\": %.3f, \"hold_ms\": %.3f, \"lockstep\": %s, \"lockstep_missed\": %ld, \"first_step_utime\": %lld, "
          "\"rt_priority\": %d, \"cpu\": %d, \"mlock\": %s, \"keep_awake\": %s",
          udp_drops, b->rtt_n, b->rtt_n ? med : -1.0, b->rtt_n ? p99 : -1.0, b->rtt_n ? mx : -1.0, a->delay_ms, a->hold_ms,
          a->lockstep ? "true" : "false", r->lock_missed, (long long)r->first_step_utime, a->rt.rt_priority, a->rt.cpu,
          a->rt.lock_memory ? "true" : "false", a->rt.keep_awake ? "true" : "false");
  if (world_opts_given(&a->wo)) {
    fprintf(f, ", \"plant_world\": ");
    world_opts_json(f, &a->wo, cli_model_path(a->model), gait_plant_adapted(r->plant));
  }
  fprintf(f, "}\n");
  fclose(f);
  return CLI_OK;
}

int cmd_sim_lcm(int argc, char **argv) {
  static sim_args a;
  static sim_run r;
  int rc = parse(argc, argv, &a);
  if (rc) return rc < 0 ? CLI_OK : rc;
  memset(&r, 0, sizeof r);
  rc = setup(&a, &r);
  if (rc == CLI_OK) {
    loop(&a, &r);
    rc = report(&a, &r);
  }
  teardown(&r);
  if (rc) return rc;
  return (!r.started || r.fell) ? CLI_FAIL : CLI_OK;
}
