#include <stdio.h>
#include <string.h>
#include "cli.h"
#include "gait/gait.h"

static const struct { const char *name; int (*fn)(int, char **); const char *help; } cmds[] = {
  {"sim", cmd_sim, "run the controller against the MuJoCo plant"},
  {"lcm", cmd_lcm, "run the controller on the robot's LCM bus"},
  {"bench", cmd_bench, "benchmarks: median and p99 against the alternatives"},
  {"info", cmd_info, "model dimensions and the networks compiled in"},
};

static void usage(FILE *f) {
  fprintf(f, "usage: gaitctl COMMAND [options]   (gaitctl COMMAND --help for each)\n\ncommands:\n");
  for (size_t i = 0; i < sizeof cmds / sizeof cmds[0]; i++) fprintf(f, "  %-8s %s\n", cmds[i].name, cmds[i].help);
  fprintf(f, "\nlibgait %s\n", GAIT_VERSION);
}

int main(int argc, char **argv) {
  if (argc < 2) { usage(stderr); return CLI_USAGE; }
  if (!strcmp(argv[1], "-h") || !strcmp(argv[1], "--help") || !strcmp(argv[1], "help")) { usage(stdout); return 0; }
  if (!strcmp(argv[1], "--version")) { printf("gaitctl (libgait) %s\n", GAIT_VERSION); return 0; }
  for (size_t i = 0; i < sizeof cmds / sizeof cmds[0]; i++)
    if (!strcmp(argv[1], cmds[i].name)) return cmds[i].fn(argc - 2, argv + 2);
  fprintf(stderr, "gaitctl: unknown command '%s' (see 'gaitctl --help')\n", argv[1]);
  return CLI_USAGE;
}
