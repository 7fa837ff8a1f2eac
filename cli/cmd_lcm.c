/* gaitctl lcm: the controller on the robot's LCM bus. Each state message runs one controller
 * tick and is answered by one motor command (cli/lcm_loop.c); this file is the transport:
 * options, lcm_create, the wait loop and the signals. */
#include <errno.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/timerfd.h>
#include <unistd.h>
#include <lcm/lcm.h>
#include "cli.h"
#include "lcm_loop.h"
#include "lcm_rt.h"

static volatile sig_atomic_t got_signal;
static void on_signal(int sig) { got_signal = sig; }

static const char *USAGE =
  "[--url URL] [--planner latent|alip] [--latent N] [--allow-untrained] [channels] [safety options]\n"
  "       [--rt-priority N] [--cpu N] [--mlock] [--keep-awake]\n"
  "\nRuns the controller on the robot's LCM bus: every libgait.state_t on the state channel runs one\n"
  "controller tick and is answered by a libgait.motor_command_t on the motor channel. Every state is\n"
  "checked (finite, quaternion, joint ranges, velocity and rate bounds, position, jump from the last\n"
  "state, utime); a rejected one is counted and not answered. A gap shorter than --hold-ms is ticked\n"
  "normally. Safety damping (motor-side kd, no torque, repeated at 100 Hz) latches on: no valid state\n"
  "for --hold-ms, --max-rejects rejected states in a row, --max-qp-fails QP failures in a row, a tick\n"
  "error; only a STAND or WALK command_t ends it. A DAMP or STOP command_t damps the same way until\n"
  "the next STAND or WALK. SIGINT/SIGTERM publish a damping command, then exit. A status_t goes out at\n"
  "--status-hz. When several states wait, only the newest is ticked and answered (the others count as\n"
  "skipped) unless --no-skip. The real-time options apply before LCM starts its receive thread, which\n"
  "inherits them; each exits with status 2 when the system refuses it.";

typedef struct {
  lcm_t *lc;
  lcm_loop *loop;
  int64_t rt_off_us;   /* CLOCK_REALTIME - monotonic, for LCM's kernel receive stamps */
} transport;

static int on_pub(void *user, const char *ch, const void *buf, int len) {
  return lcm_publish((lcm_t *)user, ch, buf, (unsigned)len);
}
static void on_state(const lcm_recv_buf_t *rb, const char *ch, void *user) {
  (void)ch;
  transport *t = user;
  double now = gait_clock_s();
  double arrival = rb->recv_utime > 0 ? 1e-6 * (double)(rb->recv_utime - t->rt_off_us) : now;
  lcm_loop_on_state(t->loop, rb->data, (int)rb->data_size, now, arrival);
}
static void on_command(const lcm_recv_buf_t *rb, const char *ch, void *user) {
  (void)ch;
  lcm_loop_on_command(((transport *)user)->loop, rb->data, (int)rb->data_size, gait_clock_s());
}

typedef struct {
  const char *url, *planner, *model, *start, *state_ch, *command_ch, *policy; /* policy: --policy, NULL: policy_nN */
  int latent, allow_untrained, quiet, no_skip;
  double duration;
  lcm_loop_opts lo;
  lcm_rt_opts rt;
} lcm_args;

/* Options into a; returns CLI_OK, CLI_USAGE (reported), or -1 after --help. */
static int parse(int argc, char **argv, lcm_args *a, gait_config *cfg) {
  const char *planner = "latent", *start = "stand";
  int max_rejects = 10, max_qp_fails = 20, qp_max_iter = 200;
  double hold_ms = 50, status_hz = 20, quat_tol = 0.01, margin = 0.1, vx = 0, vy = 0, wz = 0, height = 0;
  double speed_trim = 0, speed_trim_settle = 0;
  int seen_speed_trim = 0, seen_speed_trim_settle = 0;
  lcm_loop_opts *lo = &a->lo;
  lcm_loop_opts_default(lo);
  double max_base_vel = lo->max_base_vel, max_rate = lo->max_rate, max_joint_vel = lo->max_joint_vel;
  const lcm_rt_opts rt0 = LCM_RT_OPTS_DEFAULT;
  a->rt = rt0;
  a->url = LCM_LOOP_DEFAULT_URL;
  a->model = NULL;
  a->state_ch = "GAIT_STATE";
  a->command_ch = "GAIT_COMMAND";
  a->latent = 2;
  const cli_opt opts[] = {
    {"--url", OPT_STRING, &a->url, "URL", "LCM URL (default " LCM_LOOP_DEFAULT_URL ")", NULL},
    {"--planner", OPT_STRING, &planner, "NAME", "latent (default) or alip", NULL},
    {"--latent", OPT_INT, &a->latent, "N", "latent size of the latent planner: 2, 4 or 8 (default 2)", NULL},
    {"--policy", OPT_STRING, &a->policy, "NAME", CLI_POLICY_HELP, NULL},
    {"--allow-untrained", OPT_FLAG, &a->allow_untrained, "", "run on weights marked untrained", NULL},
    {"--model", OPT_STRING, &a->model, "FILE", "MJCF model (default: models/digit.xml)", NULL},
    {"--state-channel", OPT_STRING, &a->state_ch, "CH", "robot state in (default GAIT_STATE)", NULL},
    {"--command-channel", OPT_STRING, &a->command_ch, "CH", "operator command in (default GAIT_COMMAND)", NULL},
    {"--motor-channel", OPT_STRING, &lo->motor_channel, "CH", "motor commands out (default GAIT_MOTOR)", NULL},
    {"--status-channel", OPT_STRING, &lo->status_channel, "CH", "status out (default GAIT_STATUS)", NULL},
    {"--hold-ms", OPT_DOUBLE, &hold_ms, "MS", "no valid state this long: damping (default 50, the robot's own timeout)", NULL},
    {"--max-rejects", OPT_INT, &max_rejects, "N", "rejected states in a row that latch damping (default 10)", NULL},
    {"--max-qp-fails", OPT_INT, &max_qp_fails, "N", "ticks in a row on the QP fallback that latch damping (default 20)", NULL},
    {"--speed-trim", OPT_DOUBLE, &speed_trim, "RATE", "latent planner: the speed trim's integral rate, 1/s, 0..10 (default 0.5; 0: off, the policy alone)", &seen_speed_trim},
    {"--speed-trim-settle", OPT_DOUBLE, &speed_trim_settle, "S", "latent planner: the trim learns only once the command has held this long, s, 0..30 (default 2)", &seen_speed_trim_settle},
    {"--qp-max-iter", OPT_INT, &qp_max_iter, "N", "OSQP iterations a tick may spend, 10..10000: bounds its worst case (default 200)", NULL},
    {"--quat-tol", OPT_DOUBLE, &quat_tol, "X", "allowed | |quaternion| - 1 | (default 0.01)", NULL},
    {"--range-margin", OPT_DOUBLE, &margin, "RAD", "allowed excursion past a joint's range (default 0.1)", NULL},
    {"--max-base-vel", OPT_DOUBLE, &max_base_vel, "V", "base speed bound, m/s (default 10)", NULL},
    {"--max-rate", OPT_DOUBLE, &max_rate, "W", "base angular rate bound, rad/s (default 20)", NULL},
    {"--max-joint-vel", OPT_DOUBLE, &max_joint_vel, "W", "joint rate bound, rad/s (default 60)", NULL},
    {"--status-hz", OPT_DOUBLE, &status_hz, "HZ", "status rate (default 20)", NULL},
    {"--start", OPT_STRING, &start, "MODE", "mode before any command: stand (default), walk, damp", NULL},
    {"--speed", OPT_DOUBLE, &vx, "VX", "with --start walk: forward speed, m/s (checked as a command_t's)", NULL},
    {"--vy", OPT_DOUBLE, &vy, "VY", "with --start walk: lateral speed, m/s", NULL},
    {"--yaw-rate", OPT_DOUBLE, &wz, "WZ", "with --start walk: yaw rate, rad/s, |WZ| <= 1", NULL},
    {"--height", OPT_DOUBLE, &height, "H", "base height target, m (default: the controller's)", NULL},
    {"--duration", OPT_DOUBLE, &a->duration, "S", "exit after S wall seconds (default: until a signal)", NULL},
    {"--no-skip", OPT_FLAG, &a->no_skip, "", "tick every state in order even when behind (log replays)", NULL},
    LCM_RT_CLI_OPTS(a->rt),
    {"--quiet", OPT_FLAG, &a->quiet, "", "no summary on exit", NULL},
  };
  int rc = cli_parse("lcm", USAGE, opts, sizeof opts / sizeof opts[0], argc, argv);
  if (rc) return rc < 0 ? -1 : rc;
  gait_config_default(cfg);
  if (!strcmp(planner, "latent")) cfg->planner = GAIT_PLANNER_LATENT;
  else if (!strcmp(planner, "alip")) cfg->planner = GAIT_PLANNER_ALIP;
  else return cli_usage_error("lcm", "--planner: '%s' is not latent or alip", planner);
  a->planner = planner;
  if (a->latent != 2 && a->latent != 4 && a->latent != 8) return cli_usage_error("lcm", "--latent must be 2, 4 or 8");
  if ((rc = cli_policy_option("lcm", a->policy, cfg->planner == GAIT_PLANNER_LATENT, &a->latent))) return rc;
  if (!(hold_ms > 0 && hold_ms <= 10000)) return cli_usage_error("lcm", "--hold-ms must be in (0, 10000]");
  if (!(status_hz > 0 && status_hz <= 1000)) return cli_usage_error("lcm", "--status-hz must be in (0, 1000]");
  if (max_rejects < 1) return cli_usage_error("lcm", "--max-rejects must be at least 1");
  if (max_qp_fails < 1) return cli_usage_error("lcm", "--max-qp-fails must be at least 1");
  if (qp_max_iter < 10 || qp_max_iter > 10000) return cli_usage_error("lcm", "--qp-max-iter must be in [10, 10000]");
  if (seen_speed_trim && !(speed_trim >= 0 && speed_trim <= 10))
    return cli_usage_error("lcm", "--speed-trim must be in [0, 10] 1/s");
  if (seen_speed_trim_settle && !(speed_trim_settle >= 0 && speed_trim_settle <= 30))
    return cli_usage_error("lcm", "--speed-trim-settle must be in [0, 30] s");
  if (!(quat_tol > 0 && quat_tol < 1)) return cli_usage_error("lcm", "--quat-tol must be in (0, 1)");
  if (!(margin >= 0 && margin <= 10)) return cli_usage_error("lcm", "--range-margin must be in [0, 10]");
  if (!(max_base_vel > 0 && max_base_vel <= 1e3)) return cli_usage_error("lcm", "--max-base-vel must be in (0, 1000]");
  if (!(max_rate > 0 && max_rate <= 1e3)) return cli_usage_error("lcm", "--max-rate must be in (0, 1000]");
  if (!(max_joint_vel > 0 && max_joint_vel <= 1e3)) return cli_usage_error("lcm", "--max-joint-vel must be in (0, 1000]");
  if (!(a->duration >= 0)) return cli_usage_error("lcm", "--duration must not be negative");
  if (!strcmp(start, "stand")) lo->start.mode = GAIT_MODE_STAND;
  else if (!strcmp(start, "walk")) lo->start.mode = GAIT_MODE_WALK;
  else if (!strcmp(start, "damp")) lo->start.mode = GAIT_MODE_DAMP;
  else return cli_usage_error("lcm", "--start: '%s' is not stand, walk or damp", start);
  char why[160];
  if (lcm_loop_check_command((int)lo->start.mode, vx, vy, height, wz, why, sizeof why))
    return cli_usage_error("lcm", "--start %s --speed %g --vy %g --height %g --yaw-rate %g: %s", start, vx, vy, height, wz,
                           why);
  if ((rc = lcm_rt_check("lcm", &a->rt))) return rc;
  lo->start.vx = vx;
  lo->start.vy = vy;
  lo->start.wz = wz;
  lo->start.height = height;
  lo->hold_s = 1e-3 * hold_ms;
  lo->status_period_s = 1.0 / status_hz;
  lo->max_rejects = max_rejects;
  lo->max_qp_fails = max_qp_fails;
  lo->quat_tol = quat_tol;
  lo->range_margin = margin;
  lo->max_base_vel = max_base_vel;
  lo->max_rate = max_rate;
  lo->max_joint_vel = max_joint_vel;
  cfg->latent_n = a->latent;
  cfg->policy = a->policy;
  cfg->qp_max_iter = qp_max_iter;
  if (seen_speed_trim) cfg->speed_trim_rate = speed_trim;
  if (seen_speed_trim_settle) cfg->speed_trim_settle = speed_trim_settle;
  cfg->allow_untrained = a->allow_untrained;
  cfg->model_path = cli_model_path(a->model);
  return CLI_OK;
}

static void arm_timer(int tfd, double t) {
  struct itimerspec its;
  memset(&its, 0, sizeof its);
  if (t <= 0) t = 1e-9;
  its.it_value.tv_sec = (time_t)t;
  its.it_value.tv_nsec = (long)(1e9 * (t - floor(t)));
  if (its.it_value.tv_sec == 0 && its.it_value.tv_nsec == 0) its.it_value.tv_nsec = 1;
  timerfd_settime(tfd, TFD_TIMER_ABSTIME, &its, NULL);
}

/* Waits on the bus and an absolute-deadline timer until a signal or the duration ends. */
static int run(transport *t, int tfd, double duration) {
  lcm_loop *L = t->loop;
  const int fd = lcm_get_fileno(t->lc);
  const double t_start = gait_clock_s();
  double next_drops = t_start;
  while (!got_signal) {
    double now = gait_clock_s();
    if (duration > 0 && now - t_start >= duration) break;
    double deadline = lcm_loop_next_deadline(L);
    if (duration > 0 && t_start + duration < deadline) deadline = t_start + duration;
    arm_timer(tfd, deadline);
    struct pollfd pf[2] = {{fd, POLLIN, 0}, {tfd, POLLIN, 0}};
    int n = poll(pf, 2, -1);
    if (n < 0 && errno != EINTR) { perror("gaitctl lcm: poll"); return CLI_FAIL; }
    if (n > 0 && (pf[1].revents & POLLIN)) {
      uint64_t exp;
      if (read(tfd, &exp, sizeof exp) < 0 && errno != EAGAIN) { perror("gaitctl lcm: timerfd"); return CLI_FAIL; }
    }
    if (n > 0 && (pf[0].revents & POLLIN)) {
      t->rt_off_us = lcm_rt_realtime_offset_us();
      /* drain what is waiting, then tick only the newest state */
      for (int k = 0; k < 10000; k++) {
        if (lcm_handle(t->lc) != 0) { fprintf(stderr, "gaitctl lcm: lcm_handle failed\n"); return CLI_FAIL; }
        struct pollfd p1 = {fd, POLLIN, 0};
        if (poll(&p1, 1, 0) <= 0) break;
      }
      lcm_loop_flush(L, gait_clock_s());
    }
    now = gait_clock_s();
    if (now >= next_drops) {  /* the kernel's counters, once a second */
      L->udp_drops = lcm_rt_udp_drops();
      next_drops = now + 1.0;
    }
    lcm_loop_poll(L, now);
  }
  return CLI_OK;
}

int cmd_lcm(int argc, char **argv) {
  static lcm_args a;
  gait_config cfg;
  memset(&a, 0, sizeof a);
  int rc = parse(argc, argv, &a, &cfg);
  if (rc) return rc < 0 ? CLI_OK : rc;

  char err[600];
  static lcm_limits lim;  /* static: large, and lives as long as the loop */
  static lcm_loop loop;
  gait_model *gm = NULL;
  gait_data *gd = NULL;
  if ((rc = gait_model_load(&cfg, &gm, err, sizeof err)) || (rc = lcm_limits_from_model(gm, &lim))) {
    fprintf(stderr, "gaitctl lcm: %s\n", err);
    gait_model_free(gm);
    return CLI_USAGE;
  }
  if (gait_data_make(gm, &gd)) { fprintf(stderr, "gaitctl lcm: out of memory\n"); gait_model_free(gm); return CLI_FAIL; }
  /* before lcm_create: LCM's receive thread inherits the policy and the affinity */
  if ((rc = lcm_rt_apply("lcm", &a.rt))) { gait_data_free(gd); gait_model_free(gm); return rc; }
  lcm_t *lc = lcm_create(a.url);
  int tfd = timerfd_create(CLOCK_MONOTONIC, TFD_CLOEXEC | TFD_NONBLOCK);
  if (!lc || tfd < 0) {
    if (!lc) fprintf(stderr, "gaitctl lcm: cannot open LCM at '%s' (for multicast on lo: ip route add 224.0.0.0/4 dev lo)\n", a.url);
    else perror("gaitctl lcm: timerfd_create");
    if (lc) lcm_destroy(lc);
    lcm_rt_release();
    gait_data_free(gd); gait_model_free(gm);
    return CLI_FAIL;
  }
  if (lcm_loop_init(&loop, gm, gd, &lim, &a.lo, on_pub, lc)) {
    fprintf(stderr, "gaitctl lcm: invalid loop options\n");
    return CLI_USAGE;
  }
  loop.defer = !a.no_skip;  /* behind: answer the newest state, skip the backlog */
  static transport t;
  t.lc = lc;
  t.loop = &loop;
  t.rt_off_us = lcm_rt_realtime_offset_us();
  lcm_subscription_t *s1 = lcm_subscribe(lc, a.state_ch, on_state, &t);
  lcm_subscription_t *s2 = lcm_subscribe(lc, a.command_ch, on_command, &t);
  if (!s1 || !s2) { fprintf(stderr, "gaitctl lcm: cannot subscribe\n"); lcm_destroy(lc); return CLI_FAIL; }
  lcm_subscription_set_queue_capacity(s1, 200);  /* a stall drains as skipped states, not lost ones */
  lcm_rt_udp_watch();

  lcm_rt_catch_signals(on_signal);
  if (!a.quiet)
    fprintf(stderr, "gaitctl lcm: %s, states on %s, commands on %s, answering on %s, status on %s\n", a.url, a.state_ch,
            a.command_ch, a.lo.motor_channel, a.lo.status_channel);
  rc = run(&t, tfd, a.duration);
  lcm_loop_shutdown(&loop, gait_clock_s(), got_signal ? LIBGAIT_STATUS_T_FAULT_SIGNAL : -1);
  if (!a.quiet) {
    printf("lcm: %lld states (%lld accepted, %lld skipped as superseded, %lld missing), %lld commands, %lld motor commands"
           " sent (%lld damping), deadline misses %lld, worst tick %.0f us, QP fallbacks %lld, faults: %s%s%s\n",
           (long long)loop.states_received, (long long)loop.states_accepted, (long long)loop.states_skipped,
           (long long)loop.states_missing, (long long)loop.commands_received, (long long)loop.motor_sent,
           (long long)loop.damping_sent, (long long)loop.deadline_misses, loop.tick_worst_us,
           (long long)loop.qp_fallbacks, loop.fault_names[0] ? loop.fault_names : "none",
           loop.last_fault[0] ? "; last: " : "", loop.last_fault);
    fflush(stdout);
  }
  lcm_unsubscribe(lc, s1);
  lcm_unsubscribe(lc, s2);
  lcm_destroy(lc);
  close(tfd);
  lcm_rt_release();
  gait_data_free(gd);
  gait_model_free(gm);
  return rc;
}
