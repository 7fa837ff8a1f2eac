/* The latent-state planner (the paper's gait policy) behind the planner interface of gait/planner.h:
 *   z = encoder(x)                      x = in->x, the 61-D features (gait/features.h)
 *   s = (z, e_vbar, v^d, a_prev)        e_vbar = vbar - v^d; e_vbar and v^d in the heading frame
 *                                       (world axes rotated by the base yaw), like the action;
 *                                       a_prev = in->a_prev, the previous action
 *   a = policy(s)                       tanh times the header's per-output scale
 * with the encoder and policy headers of weights/ (gait/mlp.h). The training environment
 * (gait/env.h) builds its observation with gait_latent_state, so training sees exactly what the
 * deployed planner computes. C99, no allocation, no globals. */
#ifndef GAIT_LATENT_H
#define GAIT_LATENT_H
#include "gait/mlp.h"
#include "gait/planner.h"
#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
  int n;                       /* latent size N (2, 4 or 8) */
  const gait_net *encoder;     /* encoder_nN */
  const gait_net *policy;      /* policy_nN */
} gait_latent;

/* Finds encoder_nN and policy_nN in the registry. Unless allow_untrained: GAIT_E_UNTRAINED (err
 * says why) when the policy is marked untrained, GAIT_E_MODEL when the policy records another
 * encoder than the compiled one (gait_net_check_pair: a policy is only meaningful on the latent
 * space it learnt). GAIT_E_INVAL for N not in {2, 4, 8} or lp NULL. */
int gait_latent_init(gait_latent *lp, int n, int allow_untrained, char *err, int errlen);

/* s[n + 8] from the planner input (z through `encoder`, an encoder network of the registry or of
 * the same shape). GAIT_E_NONFINITE for NaN/inf in what it reads; GAIT_E_INVAL for NULLs. */
int gait_latent_state(const gait_net *encoder, const gait_planner_input *in, double *s);

/* One planner step: a = policy(s(in)). a[] is untouched on error. */
int gait_latent_plan(const gait_latent *lp, const gait_planner_input *in, double a[4]);

#ifdef __cplusplus
}
#endif
#endif
