/* Joint ranges and motor limits for the LCM state checks, read from the MJCF with MuJoCo
 * (gait_model keeps its mjModel private, so the CLI loads its own copy once at init). */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <mujoco/mujoco.h>
#include "lcm_loop.h"

int lcm_limits_load(const char *model_path, lcm_limits *lim, char *err, int errlen) {
  if (!model_path || !lim) return GAIT_E_INVAL;
  memset(lim, 0, sizeof *lim);
  char mjerr[512] = "";
  mjModel *m = mj_loadXML(model_path, NULL, mjerr, sizeof mjerr);
  if (!m) {
    if (err) snprintf(err, (size_t)errlen, "cannot load model %s: %s", model_path, mjerr);
    return GAIT_E_MODEL;
  }
  if (m->nq != GAIT_NQ || m->nv != GAIT_NV || m->nu != GAIT_NU) {
    if (err) snprintf(err, (size_t)errlen, "model %s has nq=%d nv=%d nu=%d, expected %d %d %d", model_path,
                      m->nq, m->nv, m->nu, GAIT_NQ, GAIT_NV, GAIT_NU);
    mj_deleteModel(m);
    return GAIT_E_MODEL;
  }
  for (int j = 0; j < m->njnt; j++) {
    if (m->jnt_type[j] != mjJNT_HINGE && m->jnt_type[j] != mjJNT_SLIDE) continue;
    int k = m->jnt_qposadr[j] - 7;
    if (k < 0 || k >= GAIT_NJ) continue;
    const char *nm = mj_id2name(m, mjOBJ_JOINT, j);
    snprintf(lim->name[k], sizeof lim->name[k], "%s", nm ? nm : "?");
    lim->limited[k] = m->jnt_limited[j] && m->jnt_range[2 * j] < m->jnt_range[2 * j + 1];
    lim->lo[k] = m->jnt_range[2 * j];
    lim->hi[k] = m->jnt_range[2 * j + 1];
  }
  for (int i = 0; i < GAIT_NU; i++) {
    double gear = fabs(m->actuator_gear[6 * i]);
    double u = fmax(fabs(m->actuator_ctrlrange[2 * i]), fabs(m->actuator_ctrlrange[2 * i + 1]));
    lim->tau_max[i] = m->actuator_ctrllimited[i] ? gear * u : 1e3;
    /* a motor at its torque limit when the joint moves at 10 rad/s: firm enough to slow a
     * falling robot down, soft enough to stay far from chatter at 1 kHz */
    lim->kd_damp[i] = 0.1 * lim->tau_max[i];
  }
  mj_deleteModel(m);
  return GAIT_OK;
}
