/* The latent-state planner: encoder -> policy state -> policy (gait/latent.h). */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "gait/features.h"
#include "gait/latent.h"

static void set_err(char *err, int n, const char *msg) {
  if (err && n > 0) snprintf(err, (size_t)n, "%s", msg);
}

static int latent_check(gait_latent *lp, int allow_untrained, char *err, int errlen) {
  char buf[512];
  if (gait_net_require_trained(lp->policy, allow_untrained)) {
    snprintf(buf, sizeof buf, "%s is untrained (%s): the latent planner would walk on random weights",
             lp->policy->name, lp->policy->training ? lp->policy->training : "no training metadata");
    set_err(err, errlen, buf);
    return GAIT_E_UNTRAINED;
  }
  /* a policy records the encoder it learnt on; another encoder is another latent space */
  int pr = gait_net_check_pair(lp->encoder, lp->policy);
  if (pr && !allow_untrained) {
    snprintf(buf, sizeof buf, "%s was trained against another %s (sha256 %.12s..., compiled %.12s...): retrain or re-export",
             lp->policy->name, lp->encoder->name, lp->policy->encoder_sha256, lp->encoder->sha256);
    set_err(err, errlen, buf);
    return pr;
  }
  return GAIT_OK;
}

int gait_latent_init(gait_latent *lp, int n, int allow_untrained, char *err, int errlen) {
  if (!lp) return GAIT_E_INVAL;
  memset(lp, 0, sizeof *lp);
  if (n != 2 && n != 4 && n != 8) {
    set_err(err, errlen, "latent size must be 2, 4 or 8");
    return GAIT_E_INVAL;
  }
  if (gait_net_find(GAIT_NET_ENCODER, n, &lp->encoder) || gait_net_find(GAIT_NET_POLICY, n, &lp->policy)) {
    set_err(err, errlen, "no encoder/policy of this latent size in the weights registry");
    return GAIT_E_INVAL;
  }
  lp->n = n;
  return latent_check(lp, allow_untrained, err, errlen);
}

int gait_latent_init_policy(gait_latent *lp, const char *policy, int allow_untrained, char *err, int errlen) {
  if (!lp || !policy) return GAIT_E_INVAL;
  memset(lp, 0, sizeof *lp);
  char buf[160];
  if (gait_net_find_name(policy, &lp->policy) || lp->policy->kind != GAIT_NET_POLICY) {
    snprintf(buf, sizeof buf, "no policy named %.64s in the weights registry", policy);
    set_err(err, errlen, buf);
    lp->policy = NULL;
    return GAIT_E_INVAL;
  }
  if (gait_net_find(GAIT_NET_ENCODER, lp->policy->latent_n, &lp->encoder)) {
    set_err(err, errlen, "no encoder of the policy's latent size in the weights registry");
    return GAIT_E_INVAL;
  }
  lp->n = lp->policy->latent_n;
  return latent_check(lp, allow_untrained, err, errlen);
}

/* sign of the swing foot's side: +1 when the left foot swings (right stance) */
static int swing_side(const gait_planner_input *in, double *side) {
  if (in->stance != GAIT_LEFT && in->stance != GAIT_RIGHT) return GAIT_E_INVAL;
  *side = in->stance == GAIT_RIGHT ? 1.0 : -1.0;
  return GAIT_OK;
}

static int frame_map(const gait_planner_input *in, const double v[4], double out[4]) {
  if (!in || !v || !out) return GAIT_E_INVAL;
  double side;
  int rc = swing_side(in, &side);
  if (rc) return rc;
  const double r[4] = {v[0], side * v[1], v[2], side * v[3]};  /* the map is its own inverse */
  for (int i = 0; i < 4; i++)
    if (!isfinite(r[i])) return GAIT_E_NONFINITE;
  memcpy(out, r, sizeof r);
  return GAIT_OK;
}

int gait_latent_state_layout(const gait_net *encoder, int layout, const gait_planner_input *in, double *s) {
  if (!encoder || !in || !s) return GAIT_E_INVAL;
  if (layout < 0 || layout >= GAIT_POLICY_LAYOUTS) return GAIT_E_INVAL;
  if (encoder->kind != GAIT_NET_ENCODER || encoder->latent_n < 1 || encoder->latent_n > GAIT_LATENT_MAX)
    return GAIT_E_INVAL;
  const int n = encoder->latent_n;
  double z[GAIT_LATENT_MAX], xm[GAIT_NX];
  const double *x = in->x;
  if ((layout & GAIT_POLICY_LAYOUT_MIRROR) && in->stance == GAIT_RIGHT) {  /* z: a left stance's code */
    gait_features_mirror(in->x, xm);
    x = xm;
  }
  int rc = gait_net_forward_d(encoder, x, z);
  if (rc) return rc;
  if (!isfinite(in->yaw) || !isfinite(in->vbar[0]) || !isfinite(in->vbar[1]) || !isfinite(in->cmd_v[0]) ||
      !isfinite(in->cmd_v[1]))
    return GAIT_E_NONFINITE;
  for (int i = 0; i < 4; i++)
    if (!isfinite(in->a_prev[i])) return GAIT_E_NONFINITE;
  double side, u_prev[4];
  if ((rc = swing_side(in, &side))) return rc;
  if ((rc = frame_map(in, in->a_prev, u_prev))) return rc;
  const double c = cos(in->yaw), sn = sin(in->yaw);
  const double ex = in->vbar[0] - in->cmd_v[0], ey = in->vbar[1] - in->cmd_v[1];
  const double e[2] = {c * ex + sn * ey, side * (-sn * ex + c * ey)};
  const double vd[2] = {c * in->cmd_v[0] + sn * in->cmd_v[1], side * (-sn * in->cmd_v[0] + c * in->cmd_v[1])};
  if (layout & GAIT_POLICY_LAYOUT_TURN) {
    if (!isfinite(in->cmd_wz)) return GAIT_E_NONFINITE;
    s[GAIT_POLICY_IN(n)] = side * in->cmd_wz;  /* a yaw rate changes sign in the y mirror */
  }
  return gait_policy_state(n, z, e, vd, u_prev, s);
}

int gait_latent_state(const gait_net *encoder, const gait_planner_input *in, double *s) {
  return gait_latent_state_layout(encoder, GAIT_POLICY_LAYOUT_PAPER, in, s);
}

int gait_latent_to_action(const gait_planner_input *in, const double u[4], double a[4]) {
  return frame_map(in, u, a);
}

int gait_latent_from_action(const gait_planner_input *in, const double a[4], double u[4]) {
  return frame_map(in, a, u);
}

int gait_latent_plan(const gait_latent *lp, const gait_planner_input *in, double a[4]) {
  if (!lp || !lp->encoder || !lp->policy || !in || !a) return GAIT_E_INVAL;
  double s[GAIT_POLICY_IN_MAX(GAIT_LATENT_MAX)], out[GAIT_ACTION_DIM];
  int rc = gait_latent_state_layout(lp->encoder, lp->policy->layout, in, s);
  if (rc) return rc;
  if ((rc = gait_net_forward_d(lp->policy, s, out))) return rc;
  return gait_latent_to_action(in, out, a);
}

int gait_latent_clamp(const gait_latent *lp, double yaw, double cmd[GAIT_CMD_AXES]) {
  if (!lp || !lp->policy || !cmd || !isfinite(yaw)) return 0;
  const gait_cmd_envelope *e = &lp->policy->envelope;
  if (!e->known) return 0;
  const double tol = 1e-9, c = cos(yaw), sn = sin(yaw);
  /* the heading-frame command: the policy's v^d up to the stance mirror of v_y (training draws v_y
   * symmetrically) */
  double h[GAIT_CMD_AXES];
  memcpy(h, cmd, sizeof h);
  h[GAIT_CMD_VX] = c * cmd[GAIT_CMD_VX] + sn * cmd[GAIT_CMD_VY];
  h[GAIT_CMD_VY] = -sn * cmd[GAIT_CMD_VX] + c * cmd[GAIT_CMD_VY];
  int mask = 0;
  for (int k = 0; k < GAIT_CMD_AXES; k++) {
    if (!(GAIT_LATENT_CLAMPED & (1 << k))) continue;
    if (h[k] < e->lo[k] - tol) { h[k] = e->lo[k]; mask |= 1 << k; }
    else if (h[k] > e->hi[k] + tol) { h[k] = e->hi[k]; mask |= 1 << k; }
  }
  if (mask) {
    cmd[GAIT_CMD_VX] = c * h[GAIT_CMD_VX] - sn * h[GAIT_CMD_VY];
    cmd[GAIT_CMD_VY] = sn * h[GAIT_CMD_VX] + c * h[GAIT_CMD_VY];
  }
  return mask;
}
