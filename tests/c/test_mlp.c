/* MLP inference against torch: the test vectors that `python -m train export` writes next to each
 * weight header (inputs and torch's outputs, float64 pass rounded to float32) must be reproduced to
 * 1e-5 absolute, by every instruction-set path (make test-mlp-isa). Also: the registry, encoder
 * pairing, bad input, the trained flag, and zero heap allocations during inference. And the clip of
 * the normalised inputs against torch's, on inputs past it. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "gait/mlp.h"
#include "testlib.h"

#include "vectors/encoder_n2.h"
#include "vectors/encoder_n4.h"
#include "vectors/encoder_n8.h"
#include "vectors/decoder_n2.h"
#include "vectors/decoder_n4.h"
#include "vectors/decoder_n8.h"
#include "vectors/policy_n2.h"
#include "vectors/policy_n4.h"
#include "vectors/policy_n8.h"
#include "vectors/policy_n2_turn_mirror.h"

typedef struct {
  const char *name;  /* a variant of another input layout, by its registry name; NULL: the paper's of kind and n */
  gait_net_kind kind;
  int n, count;
  const char *sha256;
  const float *in, *out;
  float clip;        /* the clip the past-the-clip vectors were computed with */
  int clip_count;
  const float *clip_in, *clip_out;
} vecset;

#define VS(kind, n, P, p) VSN(NULL, kind, n, P, p)
#define VSN(name, kind, n, P, p)                                                                       \
  {name, kind, n, P##_COUNT, P##_SHA256, p##_in, p##_out, P##_CLIP, P##_CLIP_COUNT, p##_clip_in, p##_clip_out}
static const vecset sets[] = {
  VS(GAIT_NET_ENCODER, 2, GAIT_TV_ENCODER_N2, gait_tv_encoder_n2),
  VS(GAIT_NET_ENCODER, 4, GAIT_TV_ENCODER_N4, gait_tv_encoder_n4),
  VS(GAIT_NET_ENCODER, 8, GAIT_TV_ENCODER_N8, gait_tv_encoder_n8),
  VS(GAIT_NET_DECODER, 2, GAIT_TV_DECODER_N2, gait_tv_decoder_n2),
  VS(GAIT_NET_DECODER, 4, GAIT_TV_DECODER_N4, gait_tv_decoder_n4),
  VS(GAIT_NET_DECODER, 8, GAIT_TV_DECODER_N8, gait_tv_decoder_n8),
  VS(GAIT_NET_POLICY, 2, GAIT_TV_POLICY_N2, gait_tv_policy_n2),
  VS(GAIT_NET_POLICY, 4, GAIT_TV_POLICY_N4, gait_tv_policy_n4),
  VS(GAIT_NET_POLICY, 8, GAIT_TV_POLICY_N8, gait_tv_policy_n8),
  /* policy_n2's weights in the mirror layout: the same network */
  VSN("policy_n2_mirror", GAIT_NET_POLICY, 2, GAIT_TV_POLICY_N2, gait_tv_policy_n2),
  VSN("policy_n2_turn_mirror", GAIT_NET_POLICY, 2, GAIT_TV_POLICY_N2_TURN_MIRROR, gait_tv_policy_n2_turn_mirror),
};

static int find_set_net(const vecset *v, const gait_net **net) {
  return v->name ? gait_net_find_name(v->name, net) : gait_net_find(v->kind, v->n, net);
}
#define NSETS ((int)(sizeof sets / sizeof sets[0]))

static void test_vectors(void) {
  double worst = 0;
  for (int s = 0; s < NSETS; s++) {
    const vecset *v = &sets[s];
    const gait_net *net = NULL;
    CHECK(find_set_net(v, &net) == GAIT_OK, "no %s N=%d %s", gait_net_kind_name(v->kind), v->n, v->name ? v->name : "");
    if (!net) continue;
    CHECK(strcmp(net->sha256, v->sha256) == 0, "%s: test vectors are for other weights (re-run make weights)",
          net->name);
    const int nin = net->dims[0], nout = net->dims[net->n_layers];
    for (int k = 0; k < v->count; k++) {
      float y[GAIT_NET_MAX_WIDTH];
      double yd[GAIT_NET_MAX_WIDTH], ind[GAIT_NET_MAX_WIDTH];
      CHECK(gait_net_forward(net, v->in + k * nin, y) == GAIT_OK, "%s forward", net->name);
      for (int i = 0; i < nin; i++) ind[i] = v->in[k * nin + i];
      CHECK(gait_net_forward_d(net, ind, yd) == GAIT_OK, "%s forward_d", net->name);
      for (int o = 0; o < nout; o++) {
        const double ref = v->out[k * nout + o];
        const double e = fabs(y[o] - ref), ed = fabs(yd[o] - ref);
        if (e > worst) worst = e;
        CHECK(e <= 1e-5, "%s vector %d output %d: C %.9g torch %.9g", net->name, k, o, y[o], ref);
        CHECK(ed <= 1e-5, "%s vector %d output %d (double API): C %.9g torch %.9g", net->name, k, o, yd[o], ref);
      }
    }
  }
  printf("test_mlp: worst |C - torch| over %d networks: %.3g\n", NSETS, worst);
}

/* Normalised inputs past the clip: the C inference clamps them as torch's training does
 * (clamp(-clip, clip) of (u - in_mean) / in_std), for a network with the clip and, through a copy
 * given it, for one without. Without the clip the same inputs give other outputs (the check bites). */
static void test_clip(void) {
  double worst = 0;
  for (int s = 0; s < NSETS; s++) {
    const vecset *v = &sets[s];
    const gait_net *net = NULL;
    if (find_set_net(v, &net) || strcmp(net->sha256, v->sha256)) continue; /* test_vectors says */
    CHECK(v->clip > 0 && (net->in_clip == 0 || net->in_clip == v->clip), "%s: clip vectors at %g, header's %g",
          net->name, v->clip, net->in_clip);
    gait_net clipped = *net, bare = *net;
    clipped.in_clip = v->clip;
    bare.in_clip = 0;
    const int nin = net->dims[0], nout = net->dims[net->n_layers];
    double moved = 0;
    for (int k = 0; k < v->clip_count; k++) {
      float y[GAIT_NET_MAX_WIDTH], y0[GAIT_NET_MAX_WIDTH];
      CHECK(gait_net_forward(&clipped, v->clip_in + k * nin, y) == GAIT_OK, "%s clipped forward", net->name);
      CHECK(gait_net_forward(&bare, v->clip_in + k * nin, y0) == GAIT_OK, "%s forward", net->name);
      for (int o = 0; o < nout; o++) {
        const double ref = v->clip_out[k * nout + o], e = fabs(y[o] - ref);
        if (e > worst) worst = e;
        CHECK(e <= 1e-5 * fmax(1.0, fabs(ref)), "%s clip vector %d output %d: C %.9g torch %.9g", net->name, k, o,
              y[o], ref);
        moved = fmax(moved, fabs(y0[o] - ref));
      }
    }
    CHECK(moved > 1e-3, "%s: the clip changes no output (max %.3g)", net->name, moved);
  }
  printf("test_mlp: worst |C - torch| past the input clip: %.3g\n", worst);
  /* a clip that is not a clip */
  const gait_net *pol;
  gait_net_find(GAIT_NET_POLICY, 2, &pol);
  gait_net bad = *pol;
  float in[GAIT_NET_MAX_WIDTH] = {0}, out[GAIT_NET_MAX_WIDTH];
  bad.in_clip = -1.0f;
  CHECK(gait_net_forward(&bad, in, out) == GAIT_E_INVAL, "negative clip");
  bad.in_clip = NAN;
  CHECK(gait_net_forward(&bad, in, out) == GAIT_E_INVAL, "NaN clip");
  bad.in_clip = INFINITY;
  CHECK(gait_net_forward(&bad, in, out) == GAIT_E_INVAL, "infinite clip");
}

static void test_registry(void) {
  CHECK(gait_net_count() == 11, "registry has %d networks", gait_net_count());
  const gait_net *net = NULL;
  for (int i = 0; i < gait_net_count(); i++) {
    CHECK(gait_net_get(i, &net) == GAIT_OK, "get %d", i);
    CHECK(net->sha256 && strlen(net->sha256) == 64, "%s: sha256", net->name);
    CHECK(net->producer && net->producer[0] && net->data && net->training && net->final_loss && net->source,
          "%s: metadata strings", net->name);
    CHECK(net->dims[0] > 0 && net->n_layers >= 3, "%s: dims", net->name);
  }
  CHECK(gait_net_get(gait_net_count(), &net) == GAIT_E_INVAL, "get past the end");
  CHECK(gait_net_get(-1, &net) == GAIT_E_INVAL, "get -1");
  CHECK(gait_net_find(GAIT_NET_POLICY, 3, &net) == GAIT_E_INVAL, "find N=3");
  CHECK(gait_net_find(GAIT_NET_ENCODER, 2, NULL) == GAIT_E_INVAL, "find NULL");
  CHECK(gait_net_find(GAIT_NET_POLICY, 4, &net) == GAIT_OK && net->kind == GAIT_NET_POLICY && net->latent_n == 4 &&
            net->dims[0] == 12 && net->dims[3] == 4,
        "policy N=4 shape");
  CHECK(strcmp(gait_net_kind_name(GAIT_NET_DECODER), "decoder") == 0, "kind name");
}

static void test_trained_flag(void) {
  const gait_net *pol;
  gait_net_find(GAIT_NET_POLICY, 2, &pol);
  gait_net copy = *pol;
  copy.trained = 0;
  CHECK(gait_net_trained(&copy) == 0, "untrained flag");
  CHECK(gait_net_require_trained(&copy, 0) == GAIT_E_UNTRAINED, "untrained refused");
  CHECK(gait_net_require_trained(&copy, 1) == GAIT_OK, "untrained allowed");
  copy.trained = 1;
  CHECK(gait_net_trained(&copy) == 1 && gait_net_require_trained(&copy, 0) == GAIT_OK, "trained accepted");
  CHECK(gait_net_trained(NULL) == 0 && gait_net_require_trained(NULL, 1) == GAIT_E_INVAL, "NULL net");
  /* the flag reported is the header's */
  CHECK(gait_net_trained(pol) == pol->trained, "trained flag");
}

static void test_pairing(void) {
  const gait_net *enc, *pol, *enc4;
  gait_net_find(GAIT_NET_ENCODER, 2, &enc);
  gait_net_find(GAIT_NET_ENCODER, 4, &enc4);
  gait_net_find(GAIT_NET_POLICY, 2, &pol);
  gait_net p = *pol;
  p.encoder_sha256 = "";
  CHECK(gait_net_check_pair(enc, &p) == GAIT_OK, "unrecorded encoder accepted");
  p.encoder_sha256 = enc->sha256;
  CHECK(gait_net_check_pair(enc, &p) == GAIT_OK, "matching encoder");
  p.encoder_sha256 = enc4->sha256;
  CHECK(gait_net_check_pair(enc, &p) == GAIT_E_MODEL, "policy of another encoder accepted");
  CHECK(gait_net_check_pair(pol, &p) == GAIT_E_INVAL && gait_net_check_pair(NULL, &p) == GAIT_E_INVAL,
        "bad arguments");
  /* the registry's own pairs are consistent */
  for (int n = 2; n <= 8; n *= 2) {
    const gait_net *e, *d, *q;
    gait_net_find(GAIT_NET_ENCODER, n, &e);
    gait_net_find(GAIT_NET_DECODER, n, &d);
    gait_net_find(GAIT_NET_POLICY, n, &q);
    CHECK(gait_net_check_pair(e, d) == GAIT_OK, "decoder_n%d is not its encoder's", n);
    if (gait_net_check_pair(e, q) != GAIT_OK)
      printf("test_mlp: note: policy_n%d was trained with another encoder than encoder_n%d\n", n, n);
  }
}

static void test_bad_input(void) {
  const gait_net *enc;
  gait_net_find(GAIT_NET_ENCODER, 4, &enc);
  float x[GAIT_NX], z[4] = {7, 7, 7, 7};
  for (int i = 0; i < GAIT_NX; i++) x[i] = enc->in_mean[i];
  x[30] = NAN;
  CHECK(gait_net_forward(enc, x, z) == GAIT_E_NONFINITE, "NaN input");
  CHECK(z[0] == 7 && z[3] == 7, "output written on error");
  x[30] = INFINITY;
  CHECK(gait_net_forward(enc, x, z) == GAIT_E_NONFINITE, "inf input");
  x[30] = -INFINITY;
  x[0] = 0;
  CHECK(gait_net_forward(enc, x, z) == GAIT_E_NONFINITE, "-inf input");
  x[30] = 0;
  CHECK(gait_net_forward(enc, x, z) == GAIT_OK, "finite input");
  double xd[GAIT_NX], zd[4];
  for (int i = 0; i < GAIT_NX; i++) xd[i] = 0;
  xd[60] = 1e300; /* finite double, not a float */
  CHECK(gait_net_forward_d(enc, xd, zd) == GAIT_E_NONFINITE, "double beyond float range");
  xd[60] = NAN;
  CHECK(gait_net_forward_d(enc, xd, zd) == GAIT_E_NONFINITE, "double NaN");
  CHECK(gait_net_forward(NULL, x, z) == GAIT_E_INVAL && gait_net_forward(enc, NULL, z) == GAIT_E_INVAL &&
            gait_net_forward(enc, x, NULL) == GAIT_E_INVAL,
        "NULL arguments");
  gait_net wrong = *enc;
  wrong.dims[1] = 100; /* not the compiled architecture */
  CHECK(gait_net_forward(&wrong, x, z) == GAIT_E_INVAL, "mismatched shape accepted");
  wrong = *enc;
  wrong.latent_n = 3;
  CHECK(gait_net_forward(&wrong, x, z) == GAIT_E_INVAL, "N=3 accepted");
}

static void test_policy_state(void) {
  const double z[2] = {0.1, 0.2}, e[2] = {0.3, 0.4}, vd[2] = {0.5, 0.6}, a[4] = {0.7, 0.8, 0.9, 1.0};
  double s[10];
  CHECK(gait_policy_state(2, z, e, vd, a, s) == GAIT_OK, "pack");
  for (int i = 0; i < 10; i++) CHECK_NEAR(s[i], 0.1 * (i + 1), 1e-15);
  CHECK(gait_policy_state(9, z, e, vd, a, s) == GAIT_E_INVAL, "n = 9");
  CHECK(gait_policy_state(2, NULL, e, vd, a, s) == GAIT_E_INVAL, "NULL z");
}

/* The 50 Hz planner path: encoder then policy, as the controller runs it. */
static void test_no_alloc(void) {
  const gait_net *enc, *pol;
  gait_net_find(GAIT_NET_ENCODER, 8, &enc);
  gait_net_find(GAIT_NET_POLICY, 8, &pol);
  double x[GAIT_NX], z[8], s[16], a[4] = {0, 0, 0, 0};
  const double e[2] = {0.1, 0}, vd[2] = {0.5, 0};
  for (int i = 0; i < GAIT_NX; i++) x[i] = 0.01 * i;
  alloc_count_begin();
  int rc = 0;
  for (int k = 0; k < 1000; k++) {
    rc |= gait_net_forward_d(enc, x, z);
    rc |= gait_policy_state(8, z, e, vd, a, s);
    rc |= gait_net_forward_d(pol, s, a);
    float xf[GAIT_NX], zf[8];
    for (int i = 0; i < GAIT_NX; i++) xf[i] = (float)x[i];
    rc |= gait_net_forward(enc, xf, zf);
  }
  long n = alloc_count_end();
  CHECK(rc == GAIT_OK, "inference failed");
  CHECK(n == 0, "%ld heap allocations during inference", n);
  /* the counter itself works: an allocation in the window is seen */
  alloc_count_begin();
  void *volatile p = malloc(16);
  free(p);
  CHECK(alloc_count_end() == 1, "allocation counter does not count");
}

int main(void) {
  test_registry();
  test_vectors();
  test_clip();
  test_trained_flag();
  test_pairing();
  test_bad_input();
  test_policy_state();
  test_no_alloc();
  return test_report("test_mlp");
}
