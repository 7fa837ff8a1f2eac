#include <stdio.h>
#include <mujoco/mujoco.h>
#include "cli.h"
#include "gait/gait.h"

int cmd_info(int argc, char **argv) {
  const char *model = NULL;
  const cli_opt opts[] = {{"--model", OPT_STRING, &model, "FILE", "MJCF model (default: models/digit.xml)", NULL}};
  int rc = cli_parse("info", "[--model FILE]", opts, 1, argc, argv);
  if (rc) return rc < 0 ? CLI_OK : rc;
  const char *path = cli_model_path(model);
  gait_plant *p = NULL;
  char err[600];
  if (gait_plant_make(path, &p, err, sizeof err)) {
    fprintf(stderr, "gaitctl info: %s\n", err);
    return CLI_USAGE;
  }
  const mjModel *m = gait_plant_mjmodel(p);
  double mass = 0;
  for (int b = 0; b < m->nbody; b++) mass += m->body_mass[b];
  printf("libgait %s, MuJoCo %d\n", GAIT_VERSION, mj_version());
  printf("model      %s\n", path);
  printf("dimensions nq=%d nv=%d nu=%d (state x: %d), bodies %d, joints %d, equalities %d\n", m->nq, m->nv,
         m->nu, m->nq + m->nv, m->nbody, m->njnt, m->neq);
  printf("mass       %.3f kg\n", mass);
  printf("physics    timestep %.4g s, %s solver, %d iterations\n", m->opt.timestep,
         m->opt.solver == mjSOL_NEWTON ? "Newton" : (m->opt.solver == mjSOL_CG ? "CG" : "PGS"), m->opt.iterations);
  printf("motors    ");
  for (int i = 0; i < m->nu; i++)
    printf(" %s(%.0f)", mj_id2name(m, mjOBJ_ACTUATOR, i), m->actuator_gear[6 * i] * m->actuator_ctrlrange[2 * i + 1]);
  printf("\n");
  gait_plant_free(p);
  return CLI_OK;
}
