/* gaitctl: shared pieces of the subcommands. */
#ifndef GAITCTL_CLI_H
#define GAITCTL_CLI_H
#include <stdio.h>
#include "gait/clock.h"

/* Exit statuses: 0 ok, 1 the run failed (fall, fault), 2 bad usage or input. */
enum { CLI_OK = 0, CLI_FAIL = 1, CLI_USAGE = 2 };

typedef enum { OPT_FLAG, OPT_INT, OPT_DOUBLE, OPT_STRING } cli_opt_kind;
typedef struct {
  const char *name;    /* "--speed" */
  cli_opt_kind kind;
  void *dst;           /* int* (FLAG, INT), double*, const char** */
  const char *metavar; /* "VX" */
  const char *help;
  int *seen;           /* optional: set to 1 when given */
} cli_opt;

/* Parses --name VALUE / --name=VALUE and flags. Prints a one-line error naming the problem and
 * returns CLI_USAGE on bad input; returns -1 after printing help for -h/--help; else CLI_OK. */
int cli_parse(const char *cmd, const char *usage, const cli_opt *opts, int nopts, int argc, char **argv);
void cli_print_help(FILE *f, const char *cmd, const char *usage, const cli_opt *opts, int nopts);
/* One-line "gaitctl CMD: message" to stderr; returns CLI_USAGE. */
int cli_usage_error(const char *cmd, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* --model, else gait_default_model_path(): $GAIT_MODEL, else the installed one, else the source tree's. */
const char *cli_model_path(const char *given);
/* --policy NAME (a policy of the registry: gaitctl info lists them) for the latent planner: sets
 * *latent_n to its latent size. CLI_OK when policy is NULL; else CLI_USAGE (reported) for a name that is
 * no policy, or when the planner is not the latent one. */
int cli_policy_option(const char *cmd, const char *policy, int latent_planner, int *latent_n);
#define CLI_POLICY_HELP "the latent planner's policy by name, as gaitctl info lists them with their input layouts (policy_n2_turn_mirror also reads the yaw rate); it sets the latent size (default policy_nN, the paper's inputs)"

int cmd_sim(int argc, char **argv);
int cmd_lcm(int argc, char **argv);
int cmd_bench(int argc, char **argv);
int cmd_info(int argc, char **argv);

/* gaitctl bench SUITE: each in its own file */
int bench_mlp(int argc, char **argv);
int bench_tick(int argc, char **argv);
int bench_lcm(int argc, char **argv);

/* `gaitctl sim --lcm`: the simulated robot on the LCM bus (cli/sim_lcm.c). */
int cmd_sim_lcm(int argc, char **argv);

/* Rendering for `gaitctl sim --video/--viewer` (cli/sim_view.c). */
struct gait_plant;
typedef struct sim_view sim_view;
typedef struct {
  const char *video_path;  /* offscreen video file, or NULL */
  int interactive;         /* open a window (needs a display) */
  int fps, width, height;
} sim_view_opts;
typedef struct {
  double t, cmd_v[2], vbar[2];
  double push[3];          /* external force on the base, N (drawn while non-zero) */
} sim_view_overlay;
/* Returns CLI_OK, or CLI_USAGE / CLI_FAIL after printing a one-line reason. */
int sim_view_open(sim_view **v, const sim_view_opts *o, struct gait_plant *plant);
/* Called once per control tick; renders when a frame is due. Returns 1 when the user closed the
 * viewer (end the run), 0 otherwise. May block while the interactive viewer is paused. */
int sim_view_frame(sim_view *v, struct gait_plant *plant, const sim_view_overlay *ov);
/* Returns CLI_OK, or CLI_FAIL when the video could not be written completely (reason printed);
 * callers may ignore it. */
int sim_view_close(sim_view *v);
#endif
