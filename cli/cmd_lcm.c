/* gaitctl lcm: the controller on the robot's LCM bus. Each state message runs one controller
 * tick and is answered by one motor command (cli/lcm_loop.c); this file is the transport:
 * options, lcm_create, the wait loop and the signals. */
#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/select.h>
#include <lcm/lcm.h>
#include "cli.h"
#include "lcm_loop.h"

static volatile sig_atomic_t got_signal;
static void on_signal(int sig) { got_signal = sig; }

static const char *USAGE =
  "[--url URL] [--planner latent|alip] [--latent N] [--allow-untrained] [channels] [safety options]\n"
  "\nRuns the controller on the robot's LCM bus: every libgait.state_t on the state channel runs one\n"
  "controller tick and is answered by a libgait.motor_command_t on the motor channel. No valid state\n"
  "for --timeout-ms, or --max-rejects rejected states in a row, latch damping, which only a STAND or\n"
  "WALK command_t ends. SIGINT/SIGTERM publish a damping command, then exit. A status_t goes out\n"
  "at --status-hz. Every state is checked; when several wait, only the newest is ticked and answered\n"
  "(the others count as skipped) unless --no-skip.";

static int on_pub(void *user, const char *ch, const void *buf, int len) {
  return lcm_publish((lcm_t *)user, ch, buf, (unsigned)len);
}
static void on_state(const lcm_recv_buf_t *rb, const char *ch, void *user) {
  (void)ch;
  lcm_loop_on_state((lcm_loop *)user, rb->data, (int)rb->data_size, cli_now());
}
static void on_command(const lcm_recv_buf_t *rb, const char *ch, void *user) {
  (void)ch;
  lcm_loop_on_command((lcm_loop *)user, rb->data, (int)rb->data_size, cli_now());
}

int cmd_lcm(int argc, char **argv) {
  const char *url = LCM_LOOP_DEFAULT_URL, *planner = "latent", *model = NULL, *start = "stand";
  const char *state_ch = "GAIT_STATE", *command_ch = "GAIT_COMMAND";
  int latent = 2, allow_untrained = 0, max_rejects = 10, quiet = 0, no_skip = 0;
  double timeout_ms = 5, status_hz = 20, duration = 0, quat_tol = 0.01, margin = 0.1, vx = 0, vy = 0, height = 0;
  lcm_loop_opts lo;
  lcm_loop_opts_default(&lo);
  const cli_opt opts[] = {
    {"--url", OPT_STRING, &url, "URL", "LCM URL (default " LCM_LOOP_DEFAULT_URL ")", NULL},
    {"--planner", OPT_STRING, &planner, "NAME", "latent (default) or alip", NULL},
    {"--latent", OPT_INT, &latent, "N", "latent size of the latent planner: 2, 4 or 8 (default 2)", NULL},
    {"--allow-untrained", OPT_FLAG, &allow_untrained, "", "run on weights marked untrained", NULL},
    {"--model", OPT_STRING, &model, "FILE", "MJCF model (default: models/digit.xml)", NULL},
    {"--state-channel", OPT_STRING, &state_ch, "CH", "robot state in (default GAIT_STATE)", NULL},
    {"--command-channel", OPT_STRING, &command_ch, "CH", "operator command in (default GAIT_COMMAND)", NULL},
    {"--motor-channel", OPT_STRING, &lo.motor_channel, "CH", "motor commands out (default GAIT_MOTOR)", NULL},
    {"--status-channel", OPT_STRING, &lo.status_channel, "CH", "status out (default GAIT_STATUS)", NULL},
    {"--timeout-ms", OPT_DOUBLE, &timeout_ms, "MS", "no valid state this long: damping (default 5)", NULL},
    {"--max-rejects", OPT_INT, &max_rejects, "N", "rejected states in a row that latch damping (default 10)", NULL},
    {"--quat-tol", OPT_DOUBLE, &quat_tol, "X", "allowed | |quaternion| - 1 | (default 0.01)", NULL},
    {"--range-margin", OPT_DOUBLE, &margin, "RAD", "allowed excursion past a joint's range (default 0.1)", NULL},
    {"--status-hz", OPT_DOUBLE, &status_hz, "HZ", "status rate (default 20)", NULL},
    {"--start", OPT_STRING, &start, "MODE", "mode before any command: stand (default), walk, damp", NULL},
    {"--speed", OPT_DOUBLE, &vx, "VX", "with --start walk: forward speed, m/s", NULL},
    {"--vy", OPT_DOUBLE, &vy, "VY", "with --start walk: lateral speed, m/s", NULL},
    {"--height", OPT_DOUBLE, &height, "H", "base height target, m (default: the controller's)", NULL},
    {"--duration", OPT_DOUBLE, &duration, "S", "exit after S wall seconds (default: until a signal)", NULL},
    {"--no-skip", OPT_FLAG, &no_skip, "", "tick every state in order even when behind (log replays)", NULL},
    {"--quiet", OPT_FLAG, &quiet, "", "no summary on exit", NULL},
  };
  int rc = cli_parse("lcm", USAGE, opts, sizeof opts / sizeof opts[0], argc, argv);
  if (rc) return rc < 0 ? CLI_OK : rc;
  gait_config cfg;
  gait_config_default(&cfg);
  if (!strcmp(planner, "latent")) cfg.planner = GAIT_PLANNER_LATENT;
  else if (!strcmp(planner, "alip")) cfg.planner = GAIT_PLANNER_ALIP;
  else return cli_usage_error("lcm", "--planner: '%s' is not latent or alip", planner);
  if (latent != 2 && latent != 4 && latent != 8) return cli_usage_error("lcm", "--latent must be 2, 4 or 8");
  if (!(timeout_ms > 0)) return cli_usage_error("lcm", "--timeout-ms must be positive");
  if (!(status_hz > 0 && status_hz <= 1000)) return cli_usage_error("lcm", "--status-hz must be in (0, 1000]");
  if (max_rejects < 1) return cli_usage_error("lcm", "--max-rejects must be at least 1");
  if (!(quat_tol > 0 && quat_tol < 1)) return cli_usage_error("lcm", "--quat-tol must be in (0, 1)");
  if (!(margin >= 0)) return cli_usage_error("lcm", "--range-margin must not be negative");
  if (duration < 0) return cli_usage_error("lcm", "--duration must not be negative");
  if (!strcmp(start, "stand")) lo.start.mode = GAIT_MODE_STAND;
  else if (!strcmp(start, "walk")) lo.start.mode = GAIT_MODE_WALK;
  else if (!strcmp(start, "damp")) lo.start.mode = GAIT_MODE_DAMP;
  else return cli_usage_error("lcm", "--start: '%s' is not stand, walk or damp", start);
  lo.start.vx = vx;
  lo.start.vy = vy;
  lo.start.height = height;
  lo.timeout_s = 1e-3 * timeout_ms;
  lo.status_period_s = 1.0 / status_hz;
  lo.max_rejects = max_rejects;
  lo.quat_tol = quat_tol;
  lo.range_margin = margin;
  cfg.latent_n = latent;
  cfg.allow_untrained = allow_untrained;
  cfg.model_path = cli_model_path(model);

  char err[600];
  static lcm_limits lim;  /* static: large, and lives as long as the loop */
  static lcm_loop loop;
  gait_model *gm = NULL;
  gait_data *gd = NULL;
  if ((rc = gait_model_load(&cfg, &gm, err, sizeof err)) || (rc = lcm_limits_load(cfg.model_path, &lim, err, sizeof err))) {
    fprintf(stderr, "gaitctl lcm: %s\n", err);
    gait_model_free(gm);
    return CLI_USAGE;
  }
  if (gait_data_make(gm, &gd)) { fprintf(stderr, "gaitctl lcm: out of memory\n"); gait_model_free(gm); return CLI_FAIL; }
  lcm_t *lc = lcm_create(url);
  if (!lc) {
    fprintf(stderr, "gaitctl lcm: cannot open LCM at '%s' (for multicast on lo: ip route add 224.0.0.0/4 dev lo)\n", url);
    gait_data_free(gd); gait_model_free(gm);
    return CLI_FAIL;
  }
  lcm_loop_init(&loop, gm, gd, &lim, &lo, on_pub, lc);
  loop.defer = !no_skip;  /* behind: answer the newest state, skip the backlog */
  lcm_subscription_t *s1 = lcm_subscribe(lc, state_ch, on_state, &loop);
  lcm_subscription_t *s2 = lcm_subscribe(lc, command_ch, on_command, &loop);
  if (!s1 || !s2) { fprintf(stderr, "gaitctl lcm: cannot subscribe\n"); lcm_destroy(lc); return CLI_FAIL; }

  struct sigaction sa;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, NULL);
  sigaction(SIGTERM, &sa, NULL);
  const int fd = lcm_get_fileno(lc);
  const double t_start = cli_now();
  if (!quiet)
    fprintf(stderr, "gaitctl lcm: %s, states on %s, commands on %s, answering on %s, status on %s\n", url, state_ch,
            command_ch, lo.motor_channel, lo.status_channel);
  while (!got_signal) {
    double now = cli_now();
    if (duration > 0 && now - t_start >= duration) break;
    double wait = lcm_loop_next_deadline(&loop) - now;
    if (duration > 0 && t_start + duration - now < wait) wait = t_start + duration - now;
    if (wait < 0) wait = 0;
    struct timeval tv = {(time_t)wait, (suseconds_t)(1e6 * (wait - floor(wait)))};
    fd_set fds;
    FD_ZERO(&fds);
    FD_SET(fd, &fds);
    int n = select(fd + 1, &fds, NULL, NULL, &tv);
    if (n < 0 && errno != EINTR) { perror("gaitctl lcm: select"); break; }
    if (n > 0) {
      /* drain what is waiting, then tick only the newest state */
      int failed = 0;
      for (int k = 0; k < 10000; k++) {
        if (lcm_handle(lc) != 0) { failed = 1; break; }
        struct timeval zero = {0, 0};
        FD_ZERO(&fds);
        FD_SET(fd, &fds);
        if (select(fd + 1, &fds, NULL, NULL, &zero) <= 0) break;
      }
      if (failed) { fprintf(stderr, "gaitctl lcm: lcm_handle failed\n"); break; }
      lcm_loop_flush(&loop, cli_now());
    }
    lcm_loop_poll(&loop, cli_now());
  }
  lcm_loop_shutdown(&loop, cli_now(), got_signal ? LIBGAIT_STATUS_T_FAULT_SIGNAL : -1);
  if (!quiet) {
    printf("lcm: %lld states (%lld accepted, %lld skipped as superseded), %lld commands, %lld motor commands sent, faults: %s%s%s\n",
           (long long)loop.states_received, (long long)loop.states_accepted, (long long)loop.states_skipped,
           (long long)loop.commands_received,
           (long long)loop.motor_sent, loop.fault_names[0] ? loop.fault_names : "none",
           loop.last_fault[0] ? "; last: " : "", loop.last_fault);
    fflush(stdout);
  }
  lcm_unsubscribe(lc, s1);
  lcm_unsubscribe(lc, s2);
  lcm_destroy(lc);
  gait_data_free(gd);
  gait_model_free(gm);
  return CLI_OK;
}
