/* Placeholder until rendering lands. */
#include "cli.h"

int sim_view_open(sim_view **v, const sim_view_opts *o, struct gait_plant *plant) {
  (void)o; (void)plant;
  *v = NULL;
  fprintf(stderr, "gaitctl sim: --video and --viewer are not implemented yet\n");
  return CLI_USAGE;
}
int sim_view_frame(sim_view *v, struct gait_plant *plant, const sim_view_overlay *ov) {
  (void)v; (void)plant; (void)ov;
  return 0;
}
void sim_view_close(sim_view *v) { (void)v; }
