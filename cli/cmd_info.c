#include <stdio.h>
#include <mujoco/mujoco.h>
#include "cli.h"
#include "gait/gait.h"
#include "gait/plant.h"

/* The networks compiled in from weights/ (libgait/src/weights.c), with their metadata. */
static void print_weights(void) {
  printf("weights    %d networks compiled in from weights/ (regenerate: make weights)\n", gait_net_count());
  for (int i = 0; i < gait_net_count(); i++) {
    const gait_net *n;
    if (gait_net_get(i, &n)) continue;
    char dims[64];
    int len = 0;
    for (int l = 0; l <= n->n_layers && len < (int)sizeof dims; l++)
      len += snprintf(dims + len, sizeof dims - (size_t)len, l ? "-%d" : "%d", n->dims[l]);
    printf("  %-14s %-18s %-9s sha256 %.16s  %s\n", n->name, dims, n->trained ? "trained" : "UNTRAINED", n->sha256,
           n->source);
    printf("    producer: %s\n    data: %s\n    training: %s; final loss: %s\n", n->producer, n->data, n->training,
           n->final_loss);
    if (n->in_clip > 0) printf("    input clip: normalised inputs clipped to +-%g\n", n->in_clip);
    else printf("    input clip: none\n");
    if (n->kind == GAIT_NET_POLICY && n->layout != GAIT_POLICY_LAYOUT_PAPER)
      printf("    input layout: %s: the paper's inputs%s%s (gaitctl sim --policy %s)\n",
             gait_policy_layout_name(n->layout), n->layout & GAIT_POLICY_LAYOUT_TURN ? ", then the commanded yaw rate" : "",
             n->layout & GAIT_POLICY_LAYOUT_MIRROR ? ", the encoder reading the state mirrored in right stance" : "",
             n->name);
    if (n->kind == GAIT_NET_POLICY) {
      const gait_cmd_envelope *e = &n->envelope;
      if (!e->known) printf("    command envelope: not recorded (the latent planner clamps nothing)\n");
      else
        printf("    command envelope: vx %g..%g m/s, vy %g..%g m/s (clamped); height %g..%g m (not clamped)\n"
               "      determined: %s\n", e->lo[GAIT_CMD_VX], e->hi[GAIT_CMD_VX], e->lo[GAIT_CMD_VY], e->hi[GAIT_CMD_VY],
               e->lo[GAIT_CMD_HEIGHT], e->hi[GAIT_CMD_HEIGHT], e->source);
    }
    if (n->kind != GAIT_NET_ENCODER) {
      const gait_net *e;
      int pair = gait_net_find(GAIT_NET_ENCODER, n->latent_n, &e) ? GAIT_E_INVAL : gait_net_check_pair(e, n);
      printf("    goes with encoder: %.16s%s\n", n->encoder_sha256[0] ? n->encoder_sha256 : "(not recorded)",
             pair == GAIT_E_MODEL ? "  -- NOT the compiled encoder_nN" : "");
    }
  }
}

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
  print_weights();
  return CLI_OK;
}
