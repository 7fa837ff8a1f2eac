/* Placeholder until the LCM robot bridge lands. */
#include "cli.h"

int cmd_sim_lcm(int argc, char **argv) {
  (void)argc; (void)argv;
  fprintf(stderr, "gaitctl sim: --lcm is not implemented yet\n");
  return CLI_USAGE;
}
