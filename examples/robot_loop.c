/* A robot's control process with libgait in it: load the controller once, start from the robot's own
 * state, then tick at 1 kHz on absolute deadlines and send the torques; on a fault, damp and stay damped.
 *
 *   robot_loop [SECONDS [VX]]     stand 1 s, then walk at VX m/s (0.3) until SECONDS (3) have passed
 *
 * Everything after the set-up runs without allocating, as a real-time thread must (docs/INTEGRATION.md).
 * Build against an installed libgait (make install):
 *   cc -std=c99 robot_loop.c robot_sim.c $(pkg-config --cflags --libs libgait-sim) -o robot_loop
 * A robot links robot_loop.c with its own robot_io.h driver and `pkg-config libgait` alone. */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include <gait/gait.h>
#include "robot_io.h"

#define TICK_NS 1000000L

static void next_deadline(struct timespec *t) {
  t->tv_nsec += TICK_NS;
  if (t->tv_nsec >= 1000000000L) { t->tv_nsec -= 1000000000L; t->tv_sec++; }
}

int main(int argc, char **argv) {
  const double seconds = argc > 1 ? atof(argv[1]) : 3.0, vx = argc > 2 ? atof(argv[2]) : 0.3;
  if (!(seconds > 0 && seconds < 3600) || !(vx > -1 && vx < 1.5)) {
    fprintf(stderr, "robot_loop: usage: robot_loop [SECONDS (0, 3600)] [VX (-1, 1.5) m/s]\n");
    return 2;
  }
  /* set-up: everything that allocates happens here */
  char err[256] = "";
  gait_config cfg;
  gait_config_default(&cfg);  /* the N = 2 latent policy, models/digit.xml (gait_default_model_path) */
  gait_model *m = NULL;
  gait_data *d = NULL;
  int rc = gait_model_load(&cfg, &m, err, sizeof err);
  if (!rc) rc = gait_data_make(m, &d);
  if (rc) { fprintf(stderr, "robot_loop: %s: %s\n", gait_strerror(rc), err); return 1; }
  if (robot_open(err, sizeof err)) { fprintf(stderr, "robot_loop: robot: %s\n", err); return 1; }
  gait_state s;
  if (robot_read_state(&s) != 0 || (rc = gait_reset(m, d, &s)) != GAIT_OK) {
    fprintf(stderr, "robot_loop: no usable first state (%s)\n", gait_strerror(rc));
    return 1;
  }

  /* the 1 kHz loop */
  gait_command cmd = {GAIT_MODE_STAND, 0, 0, 0, 0};
  gait_output out;
  long ticks = 0, missed = 0, qp_fallbacks = 0, stale = 0;
  int damping = 0;
  const long n = (long)(seconds * 1000);
  struct timespec deadline;
  clock_gettime(CLOCK_MONOTONIC, &deadline);
  for (long k = 0; k < n; k++) {
    next_deadline(&deadline);
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, NULL);
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    if ((now.tv_sec - deadline.tv_sec) * 1000000000L + (now.tv_nsec - deadline.tv_nsec) > TICK_NS) missed++;
    const int got = robot_read_state(&s);
    if (got < 0 && !damping) { fprintf(stderr, "robot_loop: robot link lost\n"); damping = 1; }
    if (got == 1) { stale++; continue; }  /* no new state: nothing to answer; the robot holds the last torques */
    if (damping) { robot_damp(); continue; }
    if (k == 1000) { cmd.mode = GAIT_MODE_WALK; cmd.vx = vx; }
    rc = gait_tick(m, d, &s, &cmd, &out);
    if (gait_tick_has_torque(rc)) {  /* GAIT_E_QP: the fallback's torques, safe to send */
      robot_write_torques(out.tau);
      qp_fallbacks += rc == GAIT_E_QP;
      ticks++;
    } else {
      fprintf(stderr, "robot_loop: tick %ld: %s: damping\n", k, gait_strerror(rc));
      damping = 1;
      robot_damp();
    }
    if (gait_fall_test(s.qpos, 0.0) != GAIT_UPRIGHT && !damping) {
      fprintf(stderr, "robot_loop: fell at %.3f s: damping\n", 1e-6 * (double)s.utime);
      damping = 1;
    }
  }
  printf("robot_loop: %ld ticks, %ld deadlines missed by more than a tick, %ld stale, %ld QP fallbacks, "
         "base at x %.3f m, %s\n", ticks, missed, stale, qp_fallbacks, s.qpos[0], damping ? "DAMPED" : "walking");
  robot_close();
  gait_data_free(d);
  gait_model_free(m);
  return damping ? 1 : 0;
}
