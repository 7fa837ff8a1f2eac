#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>
#include "cli.h"
#include "gait/controller.h"
#include "gait/mlp.h"

int cli_usage_error(const char *cmd, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  fprintf(stderr, "gaitctl %s: ", cmd);
  vfprintf(stderr, fmt, ap);
  fprintf(stderr, " (see 'gaitctl %s --help')\n", cmd);
  va_end(ap);
  return CLI_USAGE;
}

void cli_print_help(FILE *f, const char *cmd, const char *usage, const cli_opt *opts, int nopts) {
  fprintf(f, "usage: gaitctl %s %s\n\noptions:\n", cmd, usage);
  for (int i = 0; i < nopts; i++) {
    char left[64];
    snprintf(left, sizeof left, "%s%s%s", opts[i].name, opts[i].kind == OPT_FLAG ? "" : " ",
             opts[i].kind == OPT_FLAG ? "" : opts[i].metavar);
    fprintf(f, "  %-22s %s\n", left, opts[i].help);
  }
  fprintf(f, "  %-22s %s\n", "-h, --help", "show this help");
}

static int parse_value(const char *cmd, const cli_opt *o, const char *v) {
  char *end = NULL;
  errno = 0;
  switch (o->kind) {
    case OPT_INT: {
      long x = strtol(v, &end, 10);
      if (end == v || *end || errno || x < INT_MIN || x > INT_MAX)
        return cli_usage_error(cmd, "%s: '%s' is not an integer", o->name, v);
      *(int *)o->dst = (int)x;
      break;
    }
    case OPT_DOUBLE: {
      double x = strtod(v, &end);
      if (end == v || *end || errno || !isfinite(x))
        return cli_usage_error(cmd, "%s: '%s' is not a number", o->name, v);
      *(double *)o->dst = x;
      break;
    }
    case OPT_STRING:
      if (!*v) return cli_usage_error(cmd, "%s: empty value", o->name);
      *(const char **)o->dst = v;
      break;
    case OPT_FLAG: break;
  }
  return CLI_OK;
}

int cli_parse(const char *cmd, const char *usage, const cli_opt *opts, int nopts, int argc, char **argv) {
  for (int i = 0; i < argc; i++) {
    const char *a = argv[i];
    if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
      cli_print_help(stdout, cmd, usage, opts, nopts);
      return -1;
    }
    if (strncmp(a, "--", 2) != 0) return cli_usage_error(cmd, "unexpected argument '%s'", a);
    const char *eq = strchr(a, '=');
    size_t len = eq ? (size_t)(eq - a) : strlen(a);
    const cli_opt *o = NULL;
    for (int k = 0; k < nopts; k++)
      if (strlen(opts[k].name) == len && !strncmp(opts[k].name, a, len)) o = &opts[k];
    if (!o) return cli_usage_error(cmd, "unknown option '%.*s'", (int)len, a);
    if (o->kind == OPT_FLAG) {
      if (eq) return cli_usage_error(cmd, "%s takes no value", o->name);
      *(int *)o->dst = 1;
    } else {
      const char *v = eq ? eq + 1 : (i + 1 < argc ? argv[++i] : NULL);
      if (!v) return cli_usage_error(cmd, "%s needs a value (%s)", o->name, o->metavar);
      int rc = parse_value(cmd, o, v);
      if (rc) return rc;
    }
    if (o->seen) *o->seen = 1;
  }
  return CLI_OK;
}

const char *cli_model_path(const char *given) { return given ? given : gait_default_model_path(); }

int cli_policy_option(const char *cmd, const char *policy, int latent_planner, int *latent_n) {
  if (!policy) return CLI_OK;
  const gait_net *pol;
  if (gait_net_find_name(policy, &pol) || pol->kind != GAIT_NET_POLICY)
    return cli_usage_error(cmd, "--policy: no policy named '%s' (gaitctl info lists them)", policy);
  if (!latent_planner) return cli_usage_error(cmd, "--policy is the latent planner's");
  *latent_n = pol->latent_n;
  return CLI_OK;
}

