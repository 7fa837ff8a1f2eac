/* Fixed-size MLP inference (gait/mlp.h). C99, float32, no heap; only tanhf from libm.
 *
 * Speed comes from sizes that are compile-time constants in each specialised forward function
 * (one per network kind and latent size), so the compiler unrolls and vectorises every layer, and
 * from the input-major weight layout: a layer is y += x[i] * W[i][:] over i, a vector multiply-add
 * over contiguous outputs with each output summed in plain order (no reassociation needed, so no
 * -ffast-math). Outputs go in blocks whose accumulators stay in registers across the i loop.
 *
 * The rest of the speed: -O3 -ffp-contract=fast (mk/mlp.mk) for full unrolling and fused
 * multiply-adds, AVX2/FMA and AVX-512 clones of each forward function, split partial sums in the
 * narrow layers (SPLIT) and 128-wide output blocks (GAIT_MLP_BLOCK). `gaitctl bench mlp` measures
 * the inference call by call; GAIT_MLP_BLOCK and GAIT_MLP_NOSPLIT build the alternatives to compare.
 * What is left is mostly streaming the weights from L2 (145 KB for encoder + policy at N = 2). */
#include <float.h>
#include <math.h>
#include <stddef.h>
#include "gait/mlp.h"

#if defined(__GNUC__) || defined(__clang__)
#define INLINE static inline __attribute__((always_inline))
#define NOINLINE static __attribute__((noinline)) GAIT_MLP_CLONES
#else
#define INLINE static inline
#define NOINLINE static
#endif

/* x86-64 with GCC: each forward function is compiled for AVX-512, AVX2+FMA and baseline SSE2, and
 * the loader picks the best the CPU has (function multi-versioning), so the library stays portable
 * while using the wide units. Elsewhere: one plain build. */
#if !defined(GAIT_MLP_CLONES)
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && defined(__ELF__) && !defined(GAIT_SAN)
#define GAIT_MLP_CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#else
#define GAIT_MLP_CLONES
#endif
#endif

/* Output block kept in registers: 128 floats = 16 AVX or 8 AVX-512 accumulators, enough independent
 * multiply-add chains to cover the FMA latency. */
#ifndef GAIT_MLP_BLOCK
#define GAIT_MLP_BLOCK 128
#endif

/* Independent partial sums per output for narrow blocks: a block of few outputs has few
 * multiply-add chains, and each chain waits out the FMA latency; splitting the sum over i into ns
 * interleaved partial sums (added up in a fixed order at the end) gives ns times as many chains.
 * Blocks of 64 and more have enough chains without it. The order of the
 * sums is the code's, so results stay deterministic. */
#ifdef GAIT_MLP_NOSPLIT /* for measuring the split's effect */
#define SPLIT(bs, nin) 1
#else
#define SPLIT(bs, nin) ((bs) <= 4 ? MIN_(16, nin) : (bs) <= 8 ? MIN_(8, nin) : (bs) <= 16 ? MIN_(4, nin) : \
                        (bs) <= 32 ? MIN_(2, nin) : 1)
#endif
#define MIN_(a, b) ((a) < (b) ? (a) : (b))

/* y[o0 .. o0+bs) = act(b + sum_i x[i] W[i][o]); bs <= GAIT_MLP_BLOCK, all sizes constant after
 * inlining. */
INLINE void dense_block(const float *restrict w, const float *restrict b, const float *restrict x,
                        float *restrict y, const int nin, const int nout, const int o0, const int bs,
                        const int relu) {
  const int ns = SPLIT(bs, nin);
  float acc[GAIT_MLP_BLOCK];
  if (ns == 1 || bs != nout) {
    for (int k = 0; k < bs; k++) acc[k] = b[o0 + k];
    for (int i = 0; i < nin; i++) {
      const float xi = x[i];
      const float *restrict wr = w + (size_t)i * nout + o0;
      for (int k = 0; k < bs; k++) acc[k] += xi * wr[k];
    }
  } else {
    /* Narrow layer (all of it in this block): rows i..i+ns-1 of W are contiguous, so the ns
     * partial sums are one flat array p[j*bs + k] += x[i+j] W[i+j][k], updated by an elementwise
     * multiply-add with x spread to match (xs). */
    float p[GAIT_MLP_BLOCK], xs[GAIT_MLP_BLOCK];
    const int m = ns * bs;
    for (int q = 0; q < m; q++) p[q] = 0.0f;
    int i = 0;
    for (; i + ns <= nin; i += ns) {
      for (int j = 0; j < ns; j++)
        for (int k = 0; k < bs; k++) xs[j * bs + k] = x[i + j];
      const float *restrict wr = w + (size_t)i * nout;
      for (int q = 0; q < m; q++) p[q] += xs[q] * wr[q];
    }
    for (int k = 0; k < bs; k++) acc[k] = b[k] + p[k];
    for (int j = 1; j < ns; j++)
      for (int k = 0; k < bs; k++) acc[k] += p[j * bs + k];
    for (; i < nin; i++)
      for (int k = 0; k < bs; k++) acc[k] += x[i] * w[(size_t)i * nout + k];
  }
  if (relu)
    for (int k = 0; k < bs; k++) y[o0 + k] = acc[k] > 0.0f ? acc[k] : 0.0f;
  else
    for (int k = 0; k < bs; k++) y[o0 + k] = acc[k];
}

INLINE void dense(const float *restrict w, const float *restrict b, const float *restrict x,
                  float *restrict y, const int nin, const int nout, const int relu) {
  int o0 = 0;
  for (; o0 + GAIT_MLP_BLOCK <= nout; o0 += GAIT_MLP_BLOCK)
    dense_block(w, b, x, y, nin, nout, o0, GAIT_MLP_BLOCK, relu);
  if (o0 < nout) dense_block(w, b, x, y, nin, nout, o0, nout - o0, relu);
}

/* The whole network with constant sizes d[0..nl]; nl is 3 or 4. */
INLINE void forward(const gait_net *net, const float *restrict in, float *restrict out, const int nl,
                    const int d0, const int d1, const int d2, const int d3, const int d4,
                    const int tanh_out) {
  float a[GAIT_NET_MAX_WIDTH] GAIT_ALIGNED(64), c[GAIT_NET_MAX_WIDTH] GAIT_ALIGNED(64);
  const float *restrict mean = net->in_mean, *restrict sd = net->in_std;
  const float clip = net->in_clip;
  for (int i = 0; i < d0; i++) a[i] = (in[i] - mean[i]) / sd[i];
  if (clip > 0.0f) /* training's clamp(-clip, clip) of the normalised input */
    for (int i = 0; i < d0; i++) a[i] = a[i] > clip ? clip : (a[i] < -clip ? -clip : a[i]);
  dense(net->w[0], net->b[0], a, c, d0, d1, 1);
  dense(net->w[1], net->b[1], c, a, d1, d2, 1);
  const float *last;
  int nout;
  if (nl == 4) {
    dense(net->w[2], net->b[2], a, c, d2, d3, 1);
    dense(net->w[3], net->b[3], c, a, d3, d4, 0);
    last = a;
    nout = d4;
  } else {
    dense(net->w[2], net->b[2], a, c, d2, d3, 0);
    last = c;
    nout = d3;
  }
  const float *restrict sc = net->out_scale, *restrict bi = net->out_bias;
  for (int o = 0; o < nout; o++) out[o] = bi[o] + sc[o] * (tanh_out ? tanhf(last[o]) : last[o]);
}

#define ENC(n) NOINLINE void fwd_encoder_##n(const gait_net *net, const float *in, float *out) { \
    forward(net, in, out, 4, GAIT_NX, GAIT_AE_H1, GAIT_AE_H2, GAIT_AE_H3, n, 0); }
#define DEC(n) NOINLINE void fwd_decoder_##n(const gait_net *net, const float *in, float *out) { \
    forward(net, in, out, 4, n, GAIT_AE_H3, GAIT_AE_H2, GAIT_AE_H1, GAIT_NX, 0); }
#define POL(n) NOINLINE void fwd_policy_##n(const gait_net *net, const float *in, float *out) { \
    forward(net, in, out, 3, GAIT_POLICY_IN(n), GAIT_POLICY_H, GAIT_POLICY_H, GAIT_ACTION_DIM, 0, 1); }
#define POLT(n) NOINLINE void fwd_policy_turn_##n(const gait_net *net, const float *in, float *out) { \
    forward(net, in, out, 3, GAIT_POLICY_IN_TURN(n), GAIT_POLICY_H, GAIT_POLICY_H, GAIT_ACTION_DIM, 0, 1); }
ENC(2) ENC(4) ENC(8)
DEC(2) DEC(4) DEC(8)
POL(2) POL(4) POL(8)
POLT(2) POLT(4) POLT(8)

typedef void (*fwd_fn)(const gait_net *, const float *, float *);

/* The compiled kernel for this network, or NULL when its shape is not the architecture's. */
static fwd_fn kernel_for(const gait_net *net) {
  const int n = net->latent_n;
  const int *d = net->dims;
  int idx;
  if (n == 2) idx = 0;
  else if (n == 4) idx = 1;
  else if (n == 8) idx = 2;
  else return NULL;
  for (int l = 0; l < net->n_layers; l++)
    if (!net->w[l] || !net->b[l]) return NULL;
  if (!net->in_mean || !net->in_std || !net->out_scale || !net->out_bias) return NULL;
  if (!(net->in_clip >= 0.0f && net->in_clip <= FLT_MAX)) return NULL;
  switch (net->kind) {
    case GAIT_NET_ENCODER:
      if (net->n_layers != 4 || d[0] != GAIT_NX || d[1] != GAIT_AE_H1 || d[2] != GAIT_AE_H2 ||
          d[3] != GAIT_AE_H3 || d[4] != n || net->out_act != GAIT_ACT_LINEAR)
        return NULL;
      return idx == 0 ? fwd_encoder_2 : idx == 1 ? fwd_encoder_4 : fwd_encoder_8;
    case GAIT_NET_DECODER:
      if (net->n_layers != 4 || d[0] != n || d[1] != GAIT_AE_H3 || d[2] != GAIT_AE_H2 ||
          d[3] != GAIT_AE_H1 || d[4] != GAIT_NX || net->out_act != GAIT_ACT_LINEAR)
        return NULL;
      return idx == 0 ? fwd_decoder_2 : idx == 1 ? fwd_decoder_4 : fwd_decoder_8;
    case GAIT_NET_POLICY:
      if (net->n_layers != 3 || d[0] != gait_policy_in(n, net->layout) || d[1] != GAIT_POLICY_H ||
          d[2] != GAIT_POLICY_H || d[3] != GAIT_ACTION_DIM || net->out_act != GAIT_ACT_TANH)
        return NULL;
      if (net->layout & GAIT_POLICY_LAYOUT_TURN)
        return idx == 0 ? fwd_policy_turn_2 : idx == 1 ? fwd_policy_turn_4 : fwd_policy_turn_8;
      return idx == 0 ? fwd_policy_2 : idx == 1 ? fwd_policy_4 : fwd_policy_8;
  }
  return NULL;
}

int gait_net_forward(const gait_net *net, const float *in, float *out) {
  if (!net || !in || !out) return GAIT_E_INVAL;
  fwd_fn f = kernel_for(net);
  if (!f) return GAIT_E_INVAL;
  int bad = 0;
  for (int i = 0; i < net->dims[0]; i++) bad |= !isfinite(in[i]);
  if (bad) return GAIT_E_NONFINITE;
  f(net, in, out);
  return GAIT_OK;
}

int gait_net_forward_d(const gait_net *net, const double *in, double *out) {
  if (!net || !in || !out) return GAIT_E_INVAL;
  if (net->dims[0] <= 0 || net->dims[0] > GAIT_NET_MAX_WIDTH || net->n_layers < 1 ||
      net->n_layers > GAIT_NET_MAX_LAYERS)
    return GAIT_E_INVAL;
  const int nout = net->dims[net->n_layers];
  if (nout <= 0 || nout > GAIT_NET_MAX_WIDTH) return GAIT_E_INVAL;
  float fi[GAIT_NET_MAX_WIDTH], fo[GAIT_NET_MAX_WIDTH];
  for (int i = 0; i < net->dims[0]; i++) {
    if (!(in[i] >= -FLT_MAX && in[i] <= FLT_MAX)) return GAIT_E_NONFINITE; /* NaN, inf, overflow */
    fi[i] = (float)in[i];
  }
  int rc = gait_net_forward(net, fi, fo);
  if (rc) return rc;
  for (int o = 0; o < nout; o++) out[o] = fo[o];
  return GAIT_OK;
}

int gait_policy_in(int n, int layout) {
  if (n < 1 || n > GAIT_LATENT_MAX) return 0;
  if (layout < 0 || layout >= GAIT_POLICY_LAYOUTS) return 0;
  return layout & GAIT_POLICY_LAYOUT_TURN ? GAIT_POLICY_IN_TURN(n) : GAIT_POLICY_IN(n);
}

const char *gait_policy_layout_name(int layout) {
  switch (layout) {
    case GAIT_POLICY_LAYOUT_PAPER: return "paper";
    case GAIT_POLICY_LAYOUT_TURN: return "turn";
    case GAIT_POLICY_LAYOUT_MIRROR: return "mirror";
    case GAIT_POLICY_LAYOUT_TURN_MIRROR: return "turn_mirror";
  }
  return "?";
}

int gait_policy_state(int n, const double *z, const double e_vbar[2], const double v_d[2],
                      const double a_prev[4], double *s) {
  if (!z || !e_vbar || !v_d || !a_prev || !s || n < 1 || n > GAIT_LATENT_MAX) return GAIT_E_INVAL;
  for (int i = 0; i < n; i++) s[i] = z[i];
  s[n] = e_vbar[0];
  s[n + 1] = e_vbar[1];
  s[n + 2] = v_d[0];
  s[n + 3] = v_d[1];
  for (int i = 0; i < 4; i++) s[n + 4 + i] = a_prev[i];
  return GAIT_OK;
}
