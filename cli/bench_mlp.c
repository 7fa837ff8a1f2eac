/* Placeholder until the mlp benchmark lands. */
#include <stdio.h>
#include "cli.h"

int bench_mlp(int argc, char **argv) {
  const cli_opt opts[] = {{"--dummy", OPT_FLAG, NULL, "", "unused", NULL}};
  int rc = cli_parse("bench mlp", "", opts, 0, argc, argv);
  if (rc) return rc < 0 ? CLI_OK : rc;
  fprintf(stderr, "gaitctl bench mlp: not implemented yet\n");
  return CLI_FAIL;
}
