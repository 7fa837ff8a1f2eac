/* Placeholder until the LCM robot loop lands. */
#include <stdio.h>
#include "cli.h"

int cmd_lcm(int argc, char **argv) {
  const cli_opt opts[] = {{"--dummy", OPT_FLAG, NULL, "", "unused", NULL}};
  int rc = cli_parse("lcm", "[options]   (not implemented yet)", opts, 0, argc, argv);
  if (rc) return rc < 0 ? CLI_OK : rc;
  fprintf(stderr, "gaitctl lcm: not implemented yet\n");
  return CLI_FAIL;
}
