/* The simulated robot's MJCF (--plant) and its world (gait_world, gait/plant.h), one option per field:
 * the one option table of `gaitctl sim` and `gaitctl sim --lcm`. */
#ifndef GAITCTL_WORLD_OPTS_H
#define GAITCTL_WORLD_OPTS_H
#include <stdio.h>
#include "cli.h"
#include "gait/plant.h"

#define WORLD_NOPTS 29  /* --plant and one per gait_world field */

typedef struct {
  const char *plant;           /* --plant, NULL: the controller's model */
  gait_world w;                /* the world, once world_opts_finish has checked it */
  /* values as given where the option's form is not the field's */
  const char *str[WORLD_NOPTS];
  double deg[WORLD_NOPTS];
  int seen[WORLD_NOPTS];
} world_opts;

void world_opts_init(world_opts *wo);
/* The WORLD_NOPTS options, writing into wo, into opts[0 .. WORLD_NOPTS) (for cli_parse beside the
 * command's own). */
void world_opts_table(world_opts *wo, cli_opt *opts);
/* After cli_parse: the values into wo->w, checked by gait_world_check. CLI_OK, or CLI_USAGE after a
 * one-line error naming the option. */
int world_opts_finish(const char *cmd, world_opts *wo);
/* 1 when --plant or any world option was given. */
int world_opts_given(const world_opts *wo);
/* The options given, as a command line would give them ("--mass-scale 1.1 --slope-pitch 3"). */
void world_opts_format(const world_opts *wo, char *buf, size_t n);
/* A JSON object: the controller's model, the plant's MJCF, whether it goes through the adapter, the
 * options given and every field of the world. */
void world_opts_json(FILE *f, const world_opts *wo, const char *model, int adapted);
/* The simulated robot: without --plant and in the default world a copy of model_mj (the controller's
 * parsed model; NULL: parse model_path), otherwise the --plant file (else model_path) in the world.
 * CLI_OK, or CLI_USAGE after a one-line error. */
int world_opts_make_plant(const char *cmd, const world_opts *wo, const char *model_path,
                          const struct mjModel_ *model_mj, gait_plant **out);
/* The help paragraph of the world options (a string literal, for a command's usage text). */
#define WORLD_OPTS_HELP \
  "World options (--plant and those after it) set the simulated robot and its ground. Each is range-\n" \
  "checked (one line naming the option and its range, exit 2); the options given are recorded in the\n" \
  "summary. Sensor noise and bias act on the state the robot reports, which the controller reads; the\n" \
  "base position is reported exactly, and the fall check uses the true base pose against the ground\n" \
  "beneath it."
#endif
