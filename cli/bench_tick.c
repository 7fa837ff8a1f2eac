/* Placeholder until the tick benchmark lands. */
#include <stdio.h>
#include "cli.h"

int bench_tick(int argc, char **argv) {
  const cli_opt opts[] = {{"--dummy", OPT_FLAG, NULL, "", "unused", NULL}};
  int rc = cli_parse("bench tick", "", opts, 0, argc, argv);
  if (rc) return rc < 0 ? CLI_OK : rc;
  fprintf(stderr, "gaitctl bench tick: not implemented yet\n");
  return CLI_FAIL;
}
