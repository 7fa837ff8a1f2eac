/* The turning input layout of the latent planner (gait/latent.h, gait/mlp.h): the policy input is the
 * paper's, then side * cmd_wz; a network of that layout runs through its own kernel; one whose first
 * layer ignores the new input computes exactly what the paper's policy does, whatever the yaw rate;
 * the paper's layout reads no yaw rate at all. Policies are found by name. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "gait/features.h"
#include "gait/latent.h"
#include "testlib.h"

#define NI GAIT_POLICY_IN(2)
#define NT GAIT_POLICY_IN_TURN(2)

static void input(gait_planner_input *in) {
  memset(in, 0, sizeof *in);
  for (int i = 0; i < GAIT_NX; i++) in->x[i] = 0.1 * sin(0.3 * i);
  in->yaw = 0.5;
  in->vbar[0] = 0.6; in->vbar[1] = 0.1;
  in->cmd_v[0] = 0.8; in->cmd_v[1] = -0.1;
  for (int i = 0; i < 4; i++) in->a_prev[i] = 0.05 * (i + 1);
  in->stance = GAIT_LEFT;
  in->cmd_wz = 0.4;
}

static void test_sizes(void) {
  CHECK(gait_policy_in(2, GAIT_POLICY_LAYOUT_PAPER) == 10 && gait_policy_in(8, GAIT_POLICY_LAYOUT_PAPER) == 16,
        "paper layout sizes");
  CHECK(gait_policy_in(2, GAIT_POLICY_LAYOUT_TURN) == 11 && gait_policy_in(4, GAIT_POLICY_LAYOUT_TURN) == 13,
        "turning layout sizes");
  CHECK(gait_policy_in(2, 7) == 0 && gait_policy_in(0, 0) == 0 && gait_policy_in(9, 1) == 0, "bad layout or N");
  CHECK(!strcmp(gait_policy_layout_name(GAIT_POLICY_LAYOUT_TURN), "turn") &&
        !strcmp(gait_policy_layout_name(GAIT_POLICY_LAYOUT_PAPER), "paper") && !strcmp(gait_policy_layout_name(5), "?"),
        "layout names");
}

static void test_state(void) {
  gait_latent lp;
  char err[256] = "";
  CHECK(gait_latent_init(&lp, 2, 1, err, sizeof err) == GAIT_OK, "init: %s", err);
  CHECK(lp.policy->layout == GAIT_POLICY_LAYOUT_PAPER, "policy_n2 is the paper's layout");
  gait_planner_input in;
  input(&in);
  double sp[NT], st[NT];
  for (int side = 0; side < 2; side++) {
    in.stance = side ? GAIT_RIGHT : GAIT_LEFT;
    const double sign = side ? 1.0 : -1.0;
    st[NI] = 99;
    CHECK(gait_latent_state(lp.encoder, &in, sp) == GAIT_OK, "paper state");
    CHECK(gait_latent_state_layout(lp.encoder, GAIT_POLICY_LAYOUT_TURN, &in, st) == GAIT_OK, "turn state");
    for (int i = 0; i < NI; i++) CHECK(sp[i] == st[i], "input %d differs between the layouts", i);
    CHECK(st[NI] == sign * 0.4, "yaw-rate input %g, expected %g (mirrored by the swing side)", st[NI], sign * 0.4);
  }
  /* the paper's layout never reads cmd_wz; the turning one refuses a non-finite one */
  in.cmd_wz = NAN;
  CHECK(gait_latent_state(lp.encoder, &in, sp) == GAIT_OK, "paper state ignores cmd_wz");
  CHECK(gait_latent_state_layout(lp.encoder, GAIT_POLICY_LAYOUT_TURN, &in, st) == GAIT_E_NONFINITE, "NaN wz refused");
  CHECK(gait_latent_state_layout(lp.encoder, GAIT_POLICY_LAYOUTS, &in, st) == GAIT_E_INVAL, "unknown layout refused");
  CHECK(gait_latent_state_layout(lp.encoder, -1, &in, st) == GAIT_E_INVAL, "negative layout refused");
}

/* the mirror layouts: in right stance z is the encoder's of the mirrored x, in left stance of x; the
 * rest of the input is the paper's (and the turning one's yaw rate) */
static void test_mirror_state(void) {
  gait_latent lp;
  char err[256] = "";
  CHECK(gait_latent_init(&lp, 2, 1, err, sizeof err) == GAIT_OK, "init: %s", err);
  CHECK(gait_policy_in(2, GAIT_POLICY_LAYOUT_MIRROR) == 10 && gait_policy_in(2, GAIT_POLICY_LAYOUT_TURN_MIRROR) == 11,
        "mirror layout sizes");
  CHECK(!strcmp(gait_policy_layout_name(GAIT_POLICY_LAYOUT_MIRROR), "mirror") &&
        !strcmp(gait_policy_layout_name(GAIT_POLICY_LAYOUT_TURN_MIRROR), "turn_mirror"), "mirror layout names");
  gait_planner_input in, inm;
  input(&in);
  double sp[NT], sm[NT], st[NT], z[2], zm[2], xm[GAIT_NX];
  CHECK(gait_features_mirror(in.x, xm) == GAIT_OK, "mirror");
  CHECK(gait_net_forward_d(lp.encoder, in.x, z) == GAIT_OK && gait_net_forward_d(lp.encoder, xm, zm) == GAIT_OK, "z");
  CHECK(fabs(z[0] - zm[0]) + fabs(z[1] - zm[1]) > 1e-3, "the state's mirror image has another z: %g %g / %g %g",
        z[0], z[1], zm[0], zm[1]);
  for (int side = 0; side < 2; side++) {
    in.stance = side ? GAIT_RIGHT : GAIT_LEFT;
    inm = in;
    if (side) memcpy(inm.x, xm, sizeof xm);
    CHECK(gait_latent_state(lp.encoder, &inm, sp) == GAIT_OK, "paper state");
    CHECK(gait_latent_state_layout(lp.encoder, GAIT_POLICY_LAYOUT_MIRROR, &in, sm) == GAIT_OK, "mirror state");
    CHECK(gait_latent_state_layout(lp.encoder, GAIT_POLICY_LAYOUT_TURN_MIRROR, &in, st) == GAIT_OK, "turn_mirror");
    for (int i = 0; i < NI; i++) {
      CHECK(sm[i] == sp[i], "stance %d: input %d: %g, expected %g", side, i, sm[i], sp[i]);
      CHECK(st[i] == sp[i], "stance %d: turn_mirror input %d", side, i);
    }
    CHECK(st[NI] == (side ? 0.4 : -0.4), "turn_mirror yaw-rate input %g", st[NI]);
  }
}

/* policy_n2's network with one more input row in w0 (rows are inputs: w0 is input-major) */
static float w0[NT * GAIT_POLICY_H], mean[NT], sd[NT];

static gait_net widened(const gait_net *pol, float row_value) {
  gait_net t = *pol;
  memcpy(w0, pol->w[0], sizeof(float) * NI * GAIT_POLICY_H);
  for (int o = 0; o < GAIT_POLICY_H; o++) w0[NI * GAIT_POLICY_H + o] = row_value * (float)((o % 7) - 3);
  memcpy(mean, pol->in_mean, sizeof(float) * NI);
  memcpy(sd, pol->in_std, sizeof(float) * NI);
  mean[NI] = 0;
  sd[NI] = 0.3f;
  t.name = "policy_n2_turn_test";
  t.layout = GAIT_POLICY_LAYOUT_TURN;
  t.dims[0] = NT;
  t.w[0] = w0;
  t.in_mean = mean;
  t.in_std = sd;
  return t;
}

static void test_plan(void) {
  gait_latent lp;
  char err[256] = "";
  CHECK(gait_latent_init(&lp, 2, 1, err, sizeof err) == GAIT_OK, "init: %s", err);
  gait_planner_input in;
  input(&in);
  double a_paper[4], a[4];
  CHECK(gait_latent_plan(&lp, &in, a_paper) == GAIT_OK, "paper plan");
  in.cmd_wz = -0.7;
  CHECK(gait_latent_plan(&lp, &in, a) == GAIT_OK, "paper plan, another wz");
  for (int k = 0; k < 4; k++) CHECK(a[k] == a_paper[k], "the paper's policy reads wz (output %d)", k);

  /* a zero row: the paper's policy exactly, for any yaw rate and either stance */
  gait_net t = widened(lp.policy, 0.0f);
  gait_latent lt = lp;
  lt.policy = &t;
  for (int side = 0; side < 2; side++) {
    in.stance = side ? GAIT_RIGHT : GAIT_LEFT;
    CHECK(gait_latent_plan(&lp, &in, a_paper) == GAIT_OK, "paper plan");
    for (double wz = -0.9; wz <= 0.9; wz += 0.45) {
      in.cmd_wz = wz;
      CHECK(gait_latent_plan(&lt, &in, a) == GAIT_OK, "turn plan");
      for (int k = 0; k < 4; k++) CHECK(a[k] == a_paper[k], "zero-row turn policy differs (wz %g, output %d)", wz, k);
    }
  }
  /* a nonzero row: the action depends on wz, through side * wz: a left-stance wz equals a right-stance -wz
   * in the policy's frame */
  t = widened(lp.policy, 0.5f);
  double u0[4], u1[4], s[NT];
  in.stance = GAIT_LEFT;
  in.cmd_wz = 0.0;
  CHECK(gait_latent_plan(&lt, &in, a) == GAIT_OK, "turn plan wz 0");
  in.cmd_wz = 0.4;
  CHECK(gait_latent_plan(&lt, &in, a_paper) == GAIT_OK, "turn plan wz 0.4");
  double moved = 0;
  for (int k = 0; k < 4; k++) moved = fmax(moved, fabs(a[k] - a_paper[k]));
  CHECK(moved > 1e-4, "the turning policy's action does not depend on wz (%g)", moved);
  CHECK(gait_latent_state_layout(lt.encoder, GAIT_POLICY_LAYOUT_TURN, &in, s) == GAIT_OK, "state");
  CHECK(gait_net_forward_d(&t, s, u0) == GAIT_OK, "forward");
  CHECK(gait_latent_from_action(&in, a_paper, u1) == GAIT_OK, "from action");
  for (int k = 0; k < 4; k++) CHECK(u0[k] == u1[k], "plan is not policy(state_layout) (output %d)", k);

  /* a turning-layout network whose first layer has the paper's width is no compiled architecture */
  gait_net bad = t;
  bad.dims[0] = NI;
  float in_f[NT] = {0}, out_f[4];
  CHECK(gait_net_forward(&bad, in_f, out_f) == GAIT_E_INVAL, "turn layout with N + 8 inputs accepted");
  bad = *lp.policy;
  bad.layout = GAIT_POLICY_LAYOUT_TURN;
  CHECK(gait_net_forward(&bad, in_f, out_f) == GAIT_E_INVAL, "paper header marked turning accepted");

  /* no allocation in the turning plan */
  alloc_count_begin();
  for (int i = 0; i < 10; i++) gait_latent_plan(&lt, &in, a);
  CHECK(alloc_count_end() == 0, "the turning plan allocates");
}

static void test_names(void) {
  gait_latent lp, ln;
  char err[256] = "";
  CHECK(gait_latent_init(&lp, 2, 1, err, sizeof err) == GAIT_OK, "init: %s", err);
  CHECK(gait_latent_init_policy(&ln, "policy_n2", 1, err, sizeof err) == GAIT_OK, "init by name: %s", err);
  CHECK(ln.policy == lp.policy && ln.encoder == lp.encoder && ln.n == 2, "by name: the same networks");
  err[0] = 0;
  CHECK(gait_latent_init_policy(&ln, "policy_n3", 1, err, sizeof err) == GAIT_E_INVAL && strstr(err, "policy_n3"),
        "an unknown policy name: %s", err);
  CHECK(gait_latent_init_policy(&ln, "encoder_n2", 1, err, sizeof err) == GAIT_E_INVAL, "an encoder is no policy");
  const gait_net *net;
  CHECK(gait_net_find_name("decoder_n4", &net) == GAIT_OK && net->kind == GAIT_NET_DECODER && net->latent_n == 4,
        "find by name");
  CHECK(gait_net_find_name(NULL, &net) == GAIT_E_INVAL && gait_net_find_name("x", &net) == GAIT_E_INVAL, "bad names");
  /* gait_net_find gives the paper's layout for every N; every registered policy runs through a kernel */
  for (int n = 2; n <= 8; n *= 2) {
    CHECK(gait_net_find(GAIT_NET_POLICY, n, &net) == GAIT_OK && net->layout == GAIT_POLICY_LAYOUT_PAPER, "N = %d", n);
  }
  for (int i = 0; i < gait_net_count(); i++) {
    gait_net_get(i, &net);
    float in_f[GAIT_NET_MAX_WIDTH] = {0}, out_f[GAIT_NET_MAX_WIDTH];
    CHECK(gait_net_forward(net, in_f, out_f) == GAIT_OK, "%s: no kernel for its layout", net->name);
    if (net->kind == GAIT_NET_POLICY)
      CHECK(net->dims[0] == gait_policy_in(net->latent_n, net->layout), "%s: inputs not its layout's", net->name);
  }
}

int main(void) {
  test_sizes();
  test_state();
  test_mirror_state();
  test_plan();
  test_names();
  return test_report("test_turn_policy");
}
