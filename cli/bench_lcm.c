/* gaitctl bench lcm: state-in to command-out latency over LCM, median, p99 and max, beside what it
 * is made of: the controller tick alone (and its worst case, a QP that fails to max_iter), the
 * loop's handler (decode, checks, tick, encode) in-process, and a bare LCM echo between two
 * processes (the transport alone). The round trips are measured by a child process acting as the
 * robot against a real `gaitctl lcm` process, once with the default policy and once with the
 * real-time options on both sides (--rt-priority, --mlock, --keep-awake). */
#define _GNU_SOURCE
#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/select.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>
#include <sys/mman.h>
#include <lcm/lcm.h>
#include <mujoco/mujoco.h>
#include "cli.h"
#include "lcm_loop.h"
#include "lcm_rt.h"

static int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}
static void stats(double *v, int n, double *med, double *p99, double *mx) {
  if (n <= 0) { *med = *p99 = *mx = NAN; return; }
  qsort(v, (size_t)n, sizeof *v, cmp_double);
  *med = 1e6 * v[n / 2];
  *p99 = 1e6 * v[(int)floor(0.99 * (n - 1))];
  *mx = 1e6 * v[n - 1];
}

static int null_publish(void *u, const char *ch, const void *b, int n) { (void)u; (void)ch; (void)b; (void)n; return 0; }

/* --- the echo child: the transport alone --- */
static volatile sig_atomic_t echo_stop;
static void on_term(int s) { (void)s; echo_stop = 1; }
static void on_ping(const lcm_recv_buf_t *rb, const char *ch, void *u) {
  (void)ch;
  lcm_publish((lcm_t *)u, "BENCH_PONG", rb->data, rb->data_size);
}
static void echo_child(const char *url) {
  signal(SIGTERM, on_term);
  lcm_t *lc = lcm_create(url);
  if (!lc) _exit(1);
  lcm_subscribe(lc, "BENCH_PING", on_ping, lc);
  while (!echo_stop) lcm_handle_timeout(lc, 50);
  lcm_destroy(lc);
  _exit(0);
}

/* --- the robot side: publish, wait for the answer --- */
typedef struct {
  int64_t want;       /* utime being waited for */
  int got;
  int by_payload;     /* echo: the answer is the state itself */
  libgait_motor_command_t mc;
  libgait_state_t st;
} waiter;
static void on_answer(const lcm_recv_buf_t *rb, const char *ch, void *u) {
  (void)ch;
  waiter *w = u;
  if (w->by_payload) {
    if (libgait_state_t_decode(rb->data, 0, (int)rb->data_size, &w->st) > 0 && w->st.utime == w->want) w->got = 1;
  } else if (libgait_motor_command_t_decode(rb->data, 0, (int)rb->data_size, &w->mc) > 0 && w->mc.state_utime == w->want) {
    w->got = 1;
  }
}

/* n round trips at `rate`; returns the number measured into rtt (first `warm` not counted). */
static int round_trips(lcm_t *lc, const char *out_ch, waiter *w, libgait_state_t *st, int n, int warm, double rate,
                       double *rtt, int64_t *utime) {
  static uint8_t buf[2048];
  int fd = lcm_get_fileno(lc), m = 0, lost = 0;
  const int64_t period = (int64_t)(1e9 / rate);
  int64_t next = gait_clock_ns();
  for (int k = 0; k < n + warm && lost < 50; k++) {
    st->utime = *utime += 1000;
    int len = libgait_state_t_encode(buf, 0, sizeof buf, st);
    w->want = st->utime;
    w->got = 0;
    double t0 = gait_clock_s();
    lcm_publish(lc, out_ch, buf, (unsigned)len);
    while (!w->got) {
      double rem = t0 + (k < warm ? 1.0 : 0.05) - gait_clock_s();
      if (rem <= 0) break;
      struct timeval tv = {(time_t)rem, (suseconds_t)(1e6 * (rem - floor(rem)))};
      fd_set fds;
      FD_ZERO(&fds);
      FD_SET(fd, &fds);
      if (select(fd + 1, &fds, NULL, NULL, &tv) > 0) lcm_handle(lc);
    }
    double t1 = gait_clock_s();
    if (!w->got) { lost++; continue; }
    if (k >= warm) rtt[m++] = t1 - t0;
    next += period;
    if (next > gait_clock_ns()) lcm_rt_sleep_until(next, NULL);
    else next = gait_clock_ns();
  }
  return m;
}

int bench_lcm(int argc, char **argv) {
  const char *url = LCM_LOOP_DEFAULT_URL, *model = NULL, *planner = "alip";
  int n = 3000, allow_untrained = 0, rt_prio = 80;
  double rate = 1000, speed = 0;
  int speed_seen = 0;
  const cli_opt opts[] = {
    {"--n", OPT_INT, &n, "N", "round trips per measurement (default 3000)", NULL},
    {"--rate", OPT_DOUBLE, &rate, "HZ", "state rate, as a robot would send them (default 1000)", NULL},
    {"--url", OPT_STRING, &url, "URL", "LCM URL (default " LCM_LOOP_DEFAULT_URL ")", NULL},
    {"--planner", OPT_STRING, &planner, "NAME", "controller's planner: alip (default) or latent", NULL},
    {"--allow-untrained", OPT_FLAG, &allow_untrained, "", "let the latent planner run on untrained weights", NULL},
    {"--speed", OPT_DOUBLE, &speed, "VX", "command WALK at VX (default: STAND)", &speed_seen},
    {"--model", OPT_STRING, &model, "FILE", "MJCF model (default: models/digit.xml)", NULL},
    {"--rt-priority", OPT_INT, &rt_prio, "N", "SCHED_FIFO priority of the real-time round trips (default 80)", NULL},
  };
  int rc = cli_parse("bench lcm", "[--n N] [--rate HZ] [--url URL]\n\nRun it inside a network namespace with "
                     "multicast on lo (make bench-lcm does).", opts, sizeof opts / sizeof opts[0], argc, argv);
  if (rc) return rc < 0 ? CLI_OK : rc;
  if (n < 10 || n > 1000000) return cli_usage_error("bench lcm", "--n must be 10..1000000");
  if (!(rate > 0 && rate <= 20000)) return cli_usage_error("bench lcm", "--rate must be in (0, 20000]");
  if (strcmp(planner, "alip") && strcmp(planner, "latent")) return cli_usage_error("bench lcm", "--planner: alip or latent");
  if (rt_prio < 1 || rt_prio > 99) return cli_usage_error("bench lcm", "--rt-priority must be in 1..99");
  const char *path = cli_model_path(model);

  /* in-process parts */
  gait_config cfg;
  gait_config_default(&cfg);
  cfg.model_path = path;
  cfg.planner = strcmp(planner, "alip") ? GAIT_PLANNER_LATENT : GAIT_PLANNER_ALIP;
  cfg.allow_untrained = allow_untrained;
  char err[600];
  gait_model *gm = NULL;
  gait_data *gd = NULL;
  static lcm_limits lim;
  static lcm_loop loop;
  if ((rc = gait_model_load(&cfg, &gm, err, sizeof err)) || (rc = lcm_limits_from_model(gm, &lim))) {
    fprintf(stderr, "gaitctl bench lcm: %s\n", err);
    gait_model_free(gm);
    return CLI_USAGE;
  }
  gait_data_make(gm, &gd);
  double *a = malloc(sizeof(double) * (size_t)n), *b = malloc(sizeof(double) * (size_t)n);
  double *e = malloc(sizeof(double) * (size_t)n);
  double *f = malloc(sizeof(double) * (size_t)n), *g = malloc(sizeof(double) * (size_t)n);
  if (!a || !b || !e || !f || !g) { fprintf(stderr, "gaitctl bench lcm: out of memory\n"); return CLI_FAIL; }
  gait_state gs;
  memset(&gs, 0, sizeof gs);
  gait_stand_pose(gm, gs.qpos);
  gait_output out;
  gait_command cmd = {speed_seen ? GAIT_MODE_WALK : GAIT_MODE_STAND, speed, 0, 0, 0};
  gait_reset(gm, gd, &gs);
  int tick_rc = GAIT_OK;
  for (int k = 0; k < n; k++) {
    gs.utime += 1000;
    struct timespec c0, c1;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c0);
    double t0 = gait_clock_s();
    int r = gait_tick(gm, gd, &gs, &cmd, &out);
    a[k] = gait_clock_s() - t0;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c1);
    e[k] = (double)(c1.tv_sec - c0.tv_sec) + 1e-9 * (double)(c1.tv_nsec - c0.tv_nsec);
    if (!gait_tick_has_torque(r) && !tick_rc) tick_rc = r;
  }
  if (tick_rc) fprintf(stderr, "gaitctl bench lcm: gait_tick: %s\n", gait_strerror(tick_rc));
  /* the worst case: a state the QP cannot solve (upside down), every tick to max_iter, then the fallback */
  gait_state up = gs;
  up.qpos[3] = 0; up.qpos[4] = 1; up.qpos[5] = 0; up.qpos[6] = 0;
  gait_reset(gm, gd, &up);
  int qp_iter_fail = 0, fallbacks = 0;
  for (int k = 0; k < n; k++) {
    up.utime += 1000;
    struct timespec c0, c1;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c0);
    double t0 = gait_clock_s();
    gait_tick(gm, gd, &up, &cmd, &out);
    g[k] = gait_clock_s() - t0;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c1);
    f[k] = (double)(c1.tv_sec - c0.tv_sec) + 1e-9 * (double)(c1.tv_nsec - c0.tv_nsec);
    if (out.qp_iter > qp_iter_fail) qp_iter_fail = out.qp_iter;
    fallbacks += out.fallback;
  }
  if (fallbacks < n) fprintf(stderr, "gaitctl bench lcm: the upside-down state failed the QP on %d of %d ticks\n", fallbacks, n);
  lcm_loop_opts lo;
  lcm_loop_opts_default(&lo);
  lo.hold_s = 1.0;
  lo.start = cmd;
  lcm_loop_init(&loop, gm, gd, &lim, &lo, null_publish, NULL);
  libgait_state_t st;
  lcm_state_from_gait(&gs, &st);
  static uint8_t buf[2048];
  int64_t utime = 1000000;
  for (int k = 0; k < n; k++) {
    st.utime = utime += 1000;
    int len = libgait_state_t_encode(buf, 0, sizeof buf, &st);
    double t0 = gait_clock_s();
    lcm_loop_on_state(&loop, buf, len, t0, t0);
    b[k] = gait_clock_s() - t0;
  }
  int state_bytes = (int)libgait_state_t_encoded_size(&st);
  int motor_bytes = (int)libgait_motor_command_t_encoded_size(&loop.mc);
  int handled_ok = loop.states_accepted == n && !loop.damping;

  /* processes: the echo child and a real `gaitctl lcm`, each against a robot-side child, with the
   * default policy and with the real-time options */
  char exe[4096];
  ssize_t el = readlink("/proc/self/exe", exe, sizeof exe - 1);
  if (el <= 0) { fprintf(stderr, "gaitctl bench lcm: cannot find my own executable\n"); return CLI_FAIL; }
  exe[el] = 0;
  size_t bytes = sizeof(int) * 2 + sizeof(double) * 2 * (size_t)n;
  int *shm[2];
  for (int v = 0; v < 2; v++) {
    shm[v] = mmap(NULL, bytes, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0);
    if (shm[v] == MAP_FAILED) { perror("gaitctl bench lcm: mmap"); return CLI_FAIL; }
    shm[v][0] = shm[v][1] = -1;
  }
  for (int v = 0; v < 2; v++) {
    fflush(stdout);
    pid_t robot = fork();
    if (robot == 0) {
      lcm_rt_opts rt = LCM_RT_OPTS_DEFAULT;
      if (v) { rt.rt_priority = rt_prio; rt.lock_memory = 1; rt.keep_awake = 1; }
      if (lcm_rt_apply("bench lcm", &rt)) _exit(2);
      char prio[16];
      snprintf(prio, sizeof prio, "%d", rt_prio);
      pid_t echo = fork();
      if (echo == 0) echo_child(url);
      pid_t ctl = fork();
      if (ctl == 0) {
        char sp[32];
        snprintf(sp, sizeof sp, "%.17g", speed);
        char *args[32] = {exe, "lcm", "--url", (char *)url, "--model", (char *)path, "--planner", (char *)planner,
                          "--quiet", "--hold-ms", "1000", "--state-channel", "BENCH_STATE", "--motor-channel",
                          "BENCH_MOTOR", "--status-channel", "BENCH_STATUS", "--start", speed_seen ? "walk" : "stand",
                          "--speed", sp};
        int na = 21;
        if (allow_untrained) args[na++] = "--allow-untrained";
        if (v) { args[na++] = "--rt-priority"; args[na++] = prio; args[na++] = "--mlock"; args[na++] = "--keep-awake"; }
        args[na] = NULL;
        execv(exe, args);
        _exit(127);
      }
      lcm_t *lc = lcm_create(url);
      double *rtt = (double *)(shm[v] + 2);
      if (lc) {
        static waiter we, wm;
        static libgait_state_t rst;
        int64_t ut = 1000000;
        rst = st;
        we.by_payload = 1;
        lcm_subscribe(lc, "BENCH_PONG", on_answer, &we);
        lcm_subscribe(lc, "BENCH_MOTOR", on_answer, &wm);
        shm[v][0] = round_trips(lc, "BENCH_PING", &we, &rst, n, 200, rate, rtt, &ut);
        shm[v][1] = round_trips(lc, "BENCH_STATE", &wm, &rst, n, 200, rate, rtt + n, &ut);
        lcm_destroy(lc);
      }
      kill(echo, SIGTERM);
      kill(ctl, SIGINT);
      waitpid(echo, NULL, 0);
      waitpid(ctl, NULL, 0);
      lcm_rt_release();
      _exit(lc ? 0 : 1);
    }
    int wst = 0;
    waitpid(robot, &wst, 0);
    if (WIFEXITED(wst) && WEXITSTATUS(wst) == 2) return CLI_USAGE;  /* the real-time options were refused (reported) */
    if (!WIFEXITED(wst) || WEXITSTATUS(wst) != 0) {
      fprintf(stderr, "gaitctl bench lcm: cannot open LCM at '%s' (multicast needs a route: run it as make bench-lcm does,\n"
                      "  unshare -n sh -c 'ip link set lo up; ip route add 224.0.0.0/4 dev lo; gaitctl bench lcm')\n", url);
      return CLI_FAIL;
    }
  }

  double m[8], p[8], x[8];
  stats(e, n, &m[0], &p[0], &x[0]);
  stats(a, n, &m[1], &p[1], &x[1]);
  stats(f, n, &m[2], &p[2], &x[2]);
  stats(g, n, &m[3], &p[3], &x[3]);
  stats(b, n, &m[4], &p[4], &x[4]);
  int cnt[4];
  double rm[4], rp[4], rx[4];
  for (int v = 0; v < 2; v++)
    for (int r = 0; r < 2; r++) cnt[2 * r + v] = shm[v][r];
  for (int v = 0; v < 2; v++)
    for (int r = 0; r < 2; r++) stats((double *)(shm[v] + 2) + r * n, shm[v][r], &rm[2 * r + v], &rp[2 * r + v], &rx[2 * r + v]);
  printf("bench lcm: MuJoCo %d, %s planner, %s, state_t %d bytes, motor_command_t %d bytes, states at %.0f Hz over %s\n",
         mj_version(), planner, speed_seen ? "WALK" : "STAND", state_bytes, motor_bytes, rate, url);
  printf("  %-64s %9s %9s %9s %7s\n", "", "median us", "p99 us", "max us", "n");
  printf("  %-64s %9.2f %9.2f %9.2f %7d\n", "gait_tick alone, CPU time (thread clock)", m[0], p[0], x[0], n);
  printf("  %-64s %9.2f %9.2f %9.2f %7d\n", "gait_tick alone, wall time (in-process)", m[1], p[1], x[1], n);
  printf("  %-64s %9.2f %9.2f %9.2f %7d\n", "gait_tick, QP failing every tick (upside down), CPU time", m[2], p[2], x[2], n);
  printf("  %-64s %9.2f %9.2f %9.2f %7d\n", "gait_tick, QP failing every tick (upside down), wall time", m[3], p[3], x[3], n);
  printf("  %-64s %9.2f %9.2f %9.2f %7d%s\n", "loop handler: decode, checks, tick, encode", m[4], p[4], x[4], n,
         handled_ok ? "" : "  (NOT all accepted)");
  const char *rows[4] = {"LCM echo round trip, no controller (2 processes)", "  the same, real-time options",
                         "gaitctl lcm round trip: state in -> motor command out", "  the same, real-time options"};
  for (int r = 0; r < 4; r++) printf("  %-64s %9.1f %9.1f %9.1f %7d\n", rows[r], rm[r], rp[r], rx[r], cnt[r]);
  printf("  QP iterations per tick at most %d when failing (gait_config.qp_max_iter: the lean solve and a re-solve share it)\n",
         qp_iter_fail);
  printf("  real-time options: --rt-priority %d --mlock --keep-awake on the robot side and on gaitctl lcm\n", rt_prio);
  for (int r = 0; r < 4; r++)
    if (cnt[r] < n) printf("  lost round trips in row %d: %d (50 ms without an answer)\n", r + 1, n - (cnt[r] > 0 ? cnt[r] : 0));
  free(f); free(g);
  for (int v = 0; v < 2; v++) munmap(shm[v], bytes);
  free(a); free(b); free(e);
  gait_data_free(gd);
  gait_model_free(gm);
  return (cnt[0] > 0 && cnt[1] > 0 && cnt[2] > 0 && cnt[3] > 0) ? CLI_OK : CLI_FAIL;
}
