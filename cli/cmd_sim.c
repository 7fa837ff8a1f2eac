/* gaitctl sim: the controller against the MuJoCo plant. */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "cli.h"
#include "gait/gait.h"

static const char *USAGE =
  "[--stand] [--speed VX] [--duration S] [--height H] [--model FILE]\n"
  "\nRuns the controller at 1 kHz against MuJoCo, headless.\n"
  "Not there yet: walking (the task-space QP and the ALIP planner); until then every run holds the\n"
  "standing pose with a joint PD controller and says so.";

int cmd_sim(int argc, char **argv) {
  for (int i = 0; i < argc; i++)  /* the robot-on-the-bus mode has options of its own */
    if (!strcmp(argv[i], "--lcm")) return cmd_sim_lcm(argc, argv);
  int stand = 0;
  double speed = 0, duration = 10, height = 0;
  const char *model = NULL;
  sim_view_opts vo = {NULL, 0, 30, 640, 480};
  const char *size = NULL;
  const cli_opt opts[] = {
    {"--video", OPT_STRING, &vo.video_path, "FILE", "render offscreen to a video file (.mp4)", NULL},
    {"--fps", OPT_INT, &vo.fps, "N", "video frame rate (default 30)", NULL},
    {"--size", OPT_STRING, &size, "WxH", "video size (default 640x480)", NULL},
    {"--viewer", OPT_FLAG, &vo.interactive, "", "interactive MuJoCo window (needs a display)", NULL},
    {"--stand", OPT_FLAG, &stand, "", "hold the standing pose", NULL},
    {"--speed", OPT_DOUBLE, &speed, "VX", "desired forward speed, m/s", NULL},
    {"--duration", OPT_DOUBLE, &duration, "S", "simulated seconds (default 10)", NULL},
    {"--height", OPT_DOUBLE, &height, "H", "base height target, m (default 1.0)", NULL},
    {"--model", OPT_STRING, &model, "FILE", "MJCF model (default: models/digit.xml)", NULL},
  };
  int rc = cli_parse("sim", USAGE, opts, sizeof opts / sizeof opts[0], argc, argv);
  if (rc) return rc < 0 ? CLI_OK : rc;
  if (!(duration > 0)) return cli_usage_error("sim", "--duration must be positive");
  if (size && (sscanf(size, "%dx%d", &vo.width, &vo.height) != 2 || vo.width < 16 || vo.height < 16))
    return cli_usage_error("sim", "--size: '%s' is not WIDTHxHEIGHT", size);
  if (vo.fps < 1 || vo.fps > 240) return cli_usage_error("sim", "--fps must be 1..240");

  const char *path = cli_model_path(model);
  char err[600];
  gait_config cfg;
  gait_config_default(&cfg);
  cfg.model_path = path;
  gait_model *gm = NULL;
  gait_data *gd = NULL;
  gait_plant *plant = NULL;
  if ((rc = gait_model_load(&cfg, &gm, err, sizeof err)) || (rc = gait_plant_make(path, &plant, err, sizeof err))) {
    fprintf(stderr, "gaitctl sim: %s\n", err);
    gait_model_free(gm);
    return CLI_USAGE;
  }
  if (gait_data_make(gm, &gd)) { fprintf(stderr, "gaitctl sim: out of memory\n"); return CLI_FAIL; }
  if (!stand) fprintf(stderr, "gaitctl sim: walking is not implemented yet; standing instead (--speed %.2f ignored)\n", speed);

  double q0[GAIT_NQ];
  gait_stand_pose(gm, q0);
  gait_plant_reset(plant, q0, NULL);
  gait_state s;
  gait_output out;
  gait_command cmd = {GAIT_MODE_STAND, 0, 0, height};
  gait_plant_state(plant, &s);
  gait_reset(gm, gd, &s);
  sim_view *view = NULL;
  if ((vo.video_path || vo.interactive) && (rc = sim_view_open(&view, &vo, plant))) {
    gait_data_free(gd); gait_model_free(gm); gait_plant_free(plant);
    return rc;
  }
  sim_view_overlay ov = {0};
  const double dt = cfg.tick_dt;
  const long n = lround(duration / dt);
  double wall0 = cli_now(), tick_sum = 0, zmin = 1e9, zmax = -1e9;
  int fell = 0;
  for (long k = 0; k < n; k++) {
    gait_plant_state(plant, &s);
    double t0 = cli_now();
    if ((rc = gait_tick(gm, gd, &s, &cmd, &out))) { fprintf(stderr, "\ngaitctl sim: tick: %s\n", gait_strerror(rc)); break; }
    tick_sum += cli_now() - t0;
    gait_plant_set_torque(plant, out.tau);
    if ((rc = gait_plant_step(plant, dt))) { fprintf(stderr, "\ngaitctl sim: simulation diverged\n"); break; }
    double z = s.qpos[2];
    zmin = fmin(zmin, z); zmax = fmax(zmax, z);
    if (z < 0.8) { fell = 1; break; }
    if (view) {
      ov.t = gait_plant_time(plant);
      if (sim_view_frame(view, plant, &ov)) break;
    }
    if (k % 500 == 0)
      fprintf(stderr, "\rt %6.2f s  base height %.3f m  tick %.1f us ", gait_plant_time(plant), z, 1e6 * tick_sum / (k + 1));
  }
  double wall = cli_now() - wall0;
  fprintf(stderr, "\n");
  printf("sim: %.2f s simulated in %.2f s wall (%.1fx real time), base height %.3f..%.3f m, %s\n",
         gait_plant_time(plant), wall, gait_plant_time(plant) / wall, zmin, zmax,
         fell ? "FELL (base below 0.8 m)" : (rc ? "FAILED" : "stood"));
  sim_view_close(view);
  gait_data_free(gd);
  gait_model_free(gm);
  gait_plant_free(plant);
  return (fell || rc) ? CLI_FAIL : CLI_OK;
}
