/* Controller entry points. Until the task-space controller lands this is a joint PD that
 * holds the standing pose (mode STAND/WALK) or damps (DAMP/STOP). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <mujoco/mujoco.h>
#include "internal.h"
#include "gait/controller.h"

#ifndef GAIT_DEFAULT_MODEL
#define GAIT_DEFAULT_MODEL "models/digit.xml"
#endif

struct gait_model {
  gait_config cfg;
  char model_path[1024];
  mjModel *mj;
  double stand_qpos[GAIT_NQ];
  int motor_qpos[GAIT_NU], motor_qvel[GAIT_NU]; /* joint addresses of each motor */
  double tau_max[GAIT_NU];
  double kp[GAIT_NU], kd[GAIT_NU];
};

struct gait_data {
  int reset_done;
  long fallbacks;
};

void gait_config_default(gait_config *c) {
  if (!c) return;
  memset(c, 0, sizeof *c);
  c->model_path = NULL;
  c->planner = GAIT_PLANNER_LATENT;
  c->latent_n = 2;
  c->tick_dt = 0.001;
  c->planner_dt = 0.02;
  c->step_duration = 0.4;
  c->step_width = 0.27;
  c->swing_apex = 0.10;
  c->height = 1.0;
}

const char *gait_default_model_path(void) {
  const char *env = getenv("GAIT_MODEL");
  return (env && *env) ? env : GAIT_DEFAULT_MODEL;
}

static void set_err(char *err, int n, const char *msg, const char *arg) {
  if (err && n > 0) snprintf(err, (size_t)n, "%s%s%s", msg, arg ? ": " : "", arg ? arg : "");
}

int gait_model_load(const gait_config *cfg, gait_model **out, char *err, int errlen) {
  if (!out) return GAIT_E_INVAL;
  *out = NULL;
  gait_model *m = calloc(1, sizeof *m);
  if (!m) return GAIT_E_NOMEM;
  if (cfg) m->cfg = *cfg; else gait_config_default(&m->cfg);
  const char *path = m->cfg.model_path ? m->cfg.model_path : gait_default_model_path();
  snprintf(m->model_path, sizeof m->model_path, "%s", path);
  m->cfg.model_path = m->model_path;
  char mjerr[512] = "";
  m->mj = mj_loadXML(m->model_path, NULL, mjerr, sizeof mjerr);
  if (!m->mj) {
    gait_flatten_message(mjerr);
    set_err(err, errlen, "cannot load model", mjerr[0] ? mjerr : m->model_path);
    free(m);
    return GAIT_E_MODEL;
  }
  const mjModel *mj = m->mj;
  if (mj->nq != GAIT_NQ || mj->nv != GAIT_NV || mj->nu != GAIT_NU) {
    char buf[128];
    snprintf(buf, sizeof buf, "nq=%d nv=%d nu=%d, expected %d %d %d", mj->nq, mj->nv, mj->nu,
             GAIT_NQ, GAIT_NV, GAIT_NU);
    set_err(err, errlen, "model has the wrong shape", buf);
    gait_model_free(m);
    return GAIT_E_MODEL;
  }
  int key = mj_name2id(mj, mjOBJ_KEY, "stand");
  if (key < 0) {
    set_err(err, errlen, "model has no keyframe", "stand");
    gait_model_free(m);
    return GAIT_E_MODEL;
  }
  memcpy(m->stand_qpos, mj->key_qpos + key * mj->nq, sizeof m->stand_qpos);
  for (int i = 0; i < GAIT_NU; i++) {
    int jnt = mj->actuator_trnid[2 * i];
    m->motor_qpos[i] = mj->jnt_qposadr[jnt];
    m->motor_qvel[i] = mj->jnt_dofadr[jnt];
    double gear = mj->actuator_gear[6 * i];
    m->tau_max[i] = fabs(gear) * fmax(fabs(mj->actuator_ctrlrange[2 * i]), fabs(mj->actuator_ctrlrange[2 * i + 1]));
    /* stiff enough to hold the standing pose, within what the motors can give */
    m->kp[i] = m->tau_max[i] > 200 ? 400 : (m->tau_max[i] > 60 ? 200 : 100);
    m->kd[i] = 0.05 * m->kp[i];
  }
  *out = m;
  return GAIT_OK;
}

void gait_model_free(gait_model *m) {
  if (!m) return;
  if (m->mj) mj_deleteModel(m->mj);
  free(m);
}

const gait_config *gait_model_config(const gait_model *m) { return m ? &m->cfg : NULL; }

int gait_data_make(const gait_model *m, gait_data **out) {
  if (!m || !out) return GAIT_E_INVAL;
  *out = calloc(1, sizeof **out);
  return *out ? GAIT_OK : GAIT_E_NOMEM;
}

void gait_data_free(gait_data *d) { free(d); }

int gait_stand_pose(const gait_model *m, double qpos[GAIT_NQ]) {
  if (!m || !qpos) return GAIT_E_INVAL;
  memcpy(qpos, m->stand_qpos, sizeof m->stand_qpos);
  return GAIT_OK;
}

static int state_finite(const gait_state *s) {
  for (int i = 0; i < GAIT_NQ; i++) if (!isfinite(s->qpos[i])) return 0;
  for (int i = 0; i < GAIT_NV; i++) if (!isfinite(s->qvel[i])) return 0;
  return 1;
}

int gait_reset(const gait_model *m, gait_data *d, const gait_state *s) {
  if (!m || !d || !s) return GAIT_E_INVAL;
  if (!state_finite(s)) return GAIT_E_NONFINITE;
  memset(d, 0, sizeof *d);
  d->reset_done = 1;
  return GAIT_OK;
}

int gait_tick(const gait_model *m, gait_data *d, const gait_state *s, const gait_command *cmd,
              gait_output *out) {
  if (!m || !d || !s || !cmd || !out) return GAIT_E_INVAL;
  if (!d->reset_done) return GAIT_E_STATE;
  if (!state_finite(s)) return GAIT_E_NONFINITE;
  memset(out, 0, sizeof *out);
  int hold = cmd->mode == GAIT_MODE_STAND || cmd->mode == GAIT_MODE_WALK;
  for (int i = 0; i < GAIT_NU; i++) {
    double q = s->qpos[m->motor_qpos[i]], qd = s->qvel[m->motor_qvel[i]];
    double t = hold ? m->kp[i] * (m->stand_qpos[m->motor_qpos[i]] - q) - m->kd[i] * qd
                    : -m->kd[i] * qd;
    out->tau[i] = fmin(m->tau_max[i], fmax(-m->tau_max[i], t));
  }
  out->fallbacks = d->fallbacks;
  return GAIT_OK;
}
