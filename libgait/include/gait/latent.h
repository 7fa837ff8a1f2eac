/* The latent-state planner (the paper's gait policy) behind the planner interface of gait/planner.h:
 *   z = encoder(x)                      x = in->x, the 61-D features (gait/features.h)
 *   s = (z, e_vbar, v^d, a_prev)        e_vbar = vbar - v^d, v^d and a_prev = in->a_prev in the
 *                                       policy's frame (below)
 *   u = policy(s)                       tanh times the header's per-output scale
 *   a = gait_latent_to_action(in, u)    the controller's action
 * with the encoder and policy headers of weights/ (gait/mlp.h). The training environment
 * (gait/env.h) builds its observation with gait_latent_state, so training sees exactly what the
 * deployed planner computes. C99, no allocation, no globals.
 *
 * The controller's action a = (p_x, p_y, o_x, o_y) is the swing foot's landing point relative to
 * the base and the base-velocity offsets, in the heading frame (world axes rotated by the base yaw),
 * as the paper has it. The policy's frame is that heading frame mirrored by the swing side: every
 * lateral (y) component of the action, of e_vbar, of v^d and of a_prev is multiplied by +1 while the
 * left foot swings (right stance) and by -1 while the right one does. Walking is mirror-symmetric, so
 * the nominal step and its lateral feedback are then one function for either stance, and the policy
 * need not infer the side from z. Not in the paper (whose policy must read the side from z): it uses
 * the controller's stance flag. a_prev is mirrored by the current stance, so at a touchdown its
 * lateral landing component changes sign (a cue of the new step).
 *
 * The mirror layouts (GAIT_POLICY_LAYOUT_MIRROR, TURN_MIRROR) carry the mirror into z as well: in right
 * stance the encoder reads gait_features_mirror(x), so a state and its mirror image have one z (the
 * encoder was trained on both stances unmirrored; the mirrored right-stance state is a left-stance state
 * to it). In the paper's layout z differs between them, and a policy can then step differently in the
 * two stances: the latent N = 2's landings at 0.25 m/s are -0.249 / +0.202 m, and it drifts sideways.
 *
 * The turning layout (GAIT_POLICY_LAYOUT_TURN, named by the policy's header) appends one input, the
 * commanded yaw rate in the policy's frame, side * in->cmd_wz (a rate about z changes sign in the y
 * mirror). The paper's inputs already hold the command turned into the base's frame (v^d) and the
 * heading the TSC holds the torso to follows the command, so the rate is what the policy lacks: how
 * far the frame turns during the step it places the foot for, and that v^d at the end of the step is
 * not the one it reads. A yaw error against the held heading is left out: the torso, pelvis and swing
 * foot yaw tasks correct it, and the planner input does not carry the held heading. */
#ifndef GAIT_LATENT_H
#define GAIT_LATENT_H
#include "gait/api.h"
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

/* Finds encoder_nN and policy_nN (the paper's layout) in the registry. Unless allow_untrained: GAIT_E_UNTRAINED (err
 * says why) when the policy is marked untrained, GAIT_E_MODEL when the policy records another
 * encoder than the compiled one (gait_net_check_pair: a policy is only meaningful on the latent
 * space it learnt). GAIT_E_INVAL for N not in {2, 4, 8} or lp NULL. */
GAIT_API int gait_latent_init(gait_latent *lp, int n, int allow_untrained, char *err, int errlen);
/* The same with the policy of this registry name (any layout: a turning variant policy_nN_turn) and the encoder
 * of its latent size; GAIT_E_INVAL (err says so) when there is no policy of that name. */
GAIT_API int gait_latent_init_policy(gait_latent *lp, const char *policy, int allow_untrained, char *err,
                                     int errlen);

/* s[gait_policy_in(n, layout)] from the planner input (z through `encoder`, an encoder network of
 * the registry or of the same shape): the paper's n + 8 inputs, then for the turning layout
 * side * cmd_wz. GAIT_E_NONFINITE for NaN/inf in what it reads; GAIT_E_INVAL for NULLs or an
 * unknown layout. The deployed planner and the training environment both build the policy's input
 * with it. */
GAIT_API int gait_latent_state_layout(const gait_net *encoder, int layout, const gait_planner_input *in,
                                      double *s);
/* The paper's layout: gait_latent_state_layout(encoder, GAIT_POLICY_LAYOUT_PAPER, in, s). */
GAIT_API int gait_latent_state(const gait_net *encoder, const gait_planner_input *in, double *s);

/* u (policy frame) -> a (controller frame) at the planner input in, and back (the same mirror). GAIT_E_INVAL for NULLs or a stance that is neither foot, GAIT_E_NONFINITE for NaN/inf. */
GAIT_API int gait_latent_to_action(const gait_planner_input *in, const double u[4], double a[4]);
GAIT_API int gait_latent_from_action(const gait_planner_input *in, const double a[4], double u[4]);

/* The commands the latent planner acts on lie inside its policy's envelope (gait_cmd_envelope, the
 * header's CMD_*: what the training environment drew): a command outside is clamped to it, because
 * what a policy does with a v^d it never saw is unknown. cmd[GAIT_CMD_AXES] holds v^d (world frame,
 * m/s) and the commanded base height (m, the one in force); the velocity is clamped per axis in the
 * heading frame (world axes rotated by yaw, rad), which is the frame the policy reads v^d in, and
 * rotated back. The height is not clamped (GAIT_LATENT_CLAMPED): the policy reads no height, and the
 * paper's claim is that it walks base heights it was not trained on. Returns the bitmask (1 << axis)
 * of the axes that lay outside by more than 1e-9 and were clamped; 0 when the command is inside (cmd
 * untouched), when the policy records no envelope, or for NULL arguments or a non-finite yaw. The
 * controller calls it on every tick of the latent planner (not with a planner hook, nor with ALIP)
 * and counts the planner steps it clamped (gait_output.cmd_clamps). */
#define GAIT_LATENT_CLAMPED ((1 << GAIT_CMD_VX) | (1 << GAIT_CMD_VY))
GAIT_API int gait_latent_clamp(const gait_latent *lp, double yaw, double cmd[GAIT_CMD_AXES]);

/* One planner step: a = gait_latent_to_action(in, policy(s(in))). a[] is untouched on error. */
GAIT_API int gait_latent_plan(const gait_latent *lp, const gait_planner_input *in, double a[4]);

#ifdef __cplusplus
}
#endif
#endif
