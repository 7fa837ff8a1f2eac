/* ALIP planner: the closed-form flow against numerical integration, the step-to-step map of the
 * pure ALIP model driven by the planner (converges to the commanded mean velocity and the step
 * width), left/right mirror symmetry, bad input and bad parameters, no allocation. */
#include <math.h>
#include <string.h>
#include "gait/planner.h"
#include "gait/status.h"
#include "testlib.h"

static const double M = 47.9, G = 9.81;

/* x' = L/(m H), L' = m g x + tau, RK4; tau: a contact torque the point-foot ALIP does not model */
static void rk4t(double H, double dt, double tau, double *x, double *L) {
  double k1x = *L / (M * H), k1L = M * G * *x + tau;
  double k2x = (*L + 0.5 * dt * k1L) / (M * H), k2L = M * G * (*x + 0.5 * dt * k1x) + tau;
  double k3x = (*L + 0.5 * dt * k2L) / (M * H), k3L = M * G * (*x + 0.5 * dt * k2x) + tau;
  double k4x = (*L + dt * k3L) / (M * H), k4L = M * G * (*x + dt * k3x) + tau;
  *x += dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x);
  *L += dt / 6 * (k1L + 2 * k2L + 2 * k3L + k4L);
}
static void rk4(double H, double dt, double *x, double *L) { rk4t(H, dt, 0.0, x, L); }

static void sample_input(gait_planner_input *in, int stance);

static void test_flow_matches_integration(void) {
  const double Hs[] = {0.7, 0.95, 1.1};
  const double x0s[] = {-0.15, 0.0, 0.08}, L0s[] = {-30.0, 12.0, 45.0};
  for (int h = 0; h < 3; h++)
    for (int i = 0; i < 3; i++) {
      double x = x0s[i], L = L0s[i];
      const int n = 4000; /* 0.4 s at 0.1 ms */
      for (int k = 0; k < n; k++) rk4(Hs[h], 1e-4, &x, &L);
      double xc, Lc;
      CHECK(gait_alip_flow(M, Hs[h], G, 0.4, x0s[i], L0s[i], &xc, &Lc) == GAIT_OK, "flow");
      CHECK_NEAR(xc, x, 1e-9);
      CHECK_NEAR(Lc, L, 1e-7);
    }
  double xo = 1, Lo = 1;
  CHECK(gait_alip_flow(M, 1.0, G, 0.0, 0.1, 2.0, &xo, &Lo) == GAIT_OK && xo == 0.1 && Lo == 2.0,
        "zero horizon is the identity");
  CHECK(gait_alip_flow(M, 1.0, G, -0.1, 0.1, 2.0, &xo, &Lo) == GAIT_E_INVAL, "negative dt");
  CHECK(gait_alip_flow(M, 0.0, G, 0.1, 0.1, 2.0, &xo, &Lo) == GAIT_E_INVAL, "H = 0");
  CHECK(gait_alip_flow(M, 1.0, G, 0.1, NAN, 2.0, &xo, &Lo) == GAIT_E_NONFINITE, "NaN");
  CHECK(gait_alip_flow(M, 1.0, G, 0.1, 0.1, 2.0, NULL, &Lo) == GAIT_E_INVAL, "NULL");
}

/* The pure ALIP biped: point mass at constant height H above flat ground, massless legs. The base is
 * a fixed offset from the CoM, so the base-relative action is exercised. */
typedef struct {
  double H, T, W;
  double com[2], L[2];    /* world; L per plane signed like m H v (L_y, -L_x) */
  double stance_foot[2];
  int stance;
  double tau[2];          /* constant disturbance torque per plane */
  double hist[32][2];     /* CoM at the last planner calls, for vbar over one step */
  int nhist;
  double a_prev[4];
} alip_sim;
static const double BASE_OFF[3] = {0.03, -0.01, 0.15};

static void fill_input(const alip_sim *s, double t, const double vd[2], gait_planner_input *in) {
  memset(in, 0, sizeof *in);
  in->t = t;
  in->T = s->T;
  in->stance = s->stance;
  in->mass = M;
  in->height = 1.0;
  in->step_width = s->W;
  in->cmd_v[0] = vd[0];
  in->cmd_v[1] = vd[1];
  in->com[0] = s->com[0];
  in->com[1] = s->com[1];
  in->com[2] = s->H;
  for (int i = 0; i < 3; i++) in->base_pos[i] = in->com[i] + BASE_OFF[i];
  in->stance_foot[0] = s->stance_foot[0];
  in->stance_foot[1] = s->stance_foot[1];
  in->stance_foot[2] = 0.0;
  in->L_stance[0] = -s->L[1];
  in->L_stance[1] = s->L[0];
  /* vbar: mean CoM velocity over the last step, as the controller measures it (0 until a step) */
  int back = (int)lround(s->T / 0.02);
  if (s->nhist > back)
    for (int d = 0; d < 2; d++)
      in->vbar[d] = (s->hist[(s->nhist - 1) % 32][d] - s->hist[(s->nhist - 1 - back) % 32][d]) / s->T;
  memcpy(in->a_prev, s->a_prev, sizeof in->a_prev);
}

/* Walk nsteps with the planner re-planning at 50 Hz and RK4 between; returns the mean CoM velocity
 * over the last `last` steps; *spread receives the largest disagreement between the landing points
 * planned within one step (the pure model follows the prediction exactly). */
static void walk(alip_sim *s, const gait_alip_params *p, const double vd[2], int nsteps, int last,
                 double vmean[2], double *spread, double *width) {
  const int nplan = (int)lround(s->T / 0.02), sub = 20; /* 1 ms RK4 substeps */
  double c0[2] = {0, 0};
  *spread = 0;
  *width = 0;
  for (int k = 0; k < nsteps; k++) {
    if (k == nsteps - last) { c0[0] = s->com[0]; c0[1] = s->com[1]; }
    double land[2] = {0, 0}, first[2] = {0, 0};
    for (int j = 0; j < nplan; j++) {
      gait_planner_input in;
      s->hist[s->nhist % 32][0] = s->com[0];
      s->hist[s->nhist % 32][1] = s->com[1];
      s->nhist++;
      fill_input(s, j * 0.02, vd, &in);
      double a[4];
      int rc = gait_alip_plan(p, &in, a);
      CHECK(rc == GAIT_OK, "plan: %s", gait_strerror(rc));
      memcpy(s->a_prev, a, sizeof s->a_prev);
      land[0] = in.base_pos[0] + a[0];
      land[1] = in.base_pos[1] + a[1];
      if (j == 0) { first[0] = land[0]; first[1] = land[1]; }
      *spread = fmax(*spread, fmax(fabs(land[0] - first[0]), fabs(land[1] - first[1])));
      for (int i = 0; i < sub; i++)
        for (int d = 0; d < 2; d++) {
          double x = s->com[d] - s->stance_foot[d];
          rk4t(s->H, 0.02 / sub, s->tau[d], &x, &s->L[d]);
          s->com[d] = s->stance_foot[d] + x;
        }
    }
    if (k >= nsteps - last) {
      double w = fabs(land[1] - s->stance_foot[1]);
      *width += w / last;
    }
    /* touchdown: L about the new contact equals L about the old one (same height, no vertical
     * CoM velocity); the new stance foot is where the swing foot was sent */
    s->stance_foot[0] = land[0];
    s->stance_foot[1] = land[1];
    s->stance = 1 - s->stance;
  }
  vmean[0] = (s->com[0] - c0[0]) / (last * s->T);
  vmean[1] = (s->com[1] - c0[1]) / (last * s->T);
}

static void start(alip_sim *s, double H, double T, double W) {
  memset(s, 0, sizeof *s);
  s->H = H; s->T = T; s->W = W;
  s->stance = GAIT_LEFT;
  s->stance_foot[1] = 0.5 * W;  /* standing: CoM midway between the feet, at rest */
}

static void test_periodic_gait(void) {
  gait_alip_params p;
  gait_alip_params_default(&p);
  p.velocity_offsets = 0; /* the pure ALIP placement; the integral correction is tested below */
  const double vxs[] = {-0.5, 0.0, 0.3, 0.7, 1.0, 1.4}, vys[] = {-0.2, 0.0, 0.1, 0.2};
  const double Ts[] = {0.36, 0.4}, Hs[] = {0.9, 1.0};
  for (int a = 0; a < 2; a++)
    for (int i = 0; i < 6; i++)
      for (int j = 0; j < 4; j++) {
        alip_sim s;
        start(&s, Hs[a], Ts[a], 0.27);
        double vd[2] = {vxs[i], vys[j]}, v[2], spread, width;
        walk(&s, &p, vd, 40, 20, v, &spread, &width);
        CHECK(fabs(v[0] - vd[0]) < 2e-3 && fabs(v[1] - vd[1]) < 2e-3,
              "H %.2f T %.2f v^d (%.2f, %.2f): mean velocity (%.4f, %.4f)", Hs[a], Ts[a], vd[0], vd[1],
              v[0], v[1]);
        /* the mean lateral foot spacing is the step width (the steps alternate W +- v_y T) */
        CHECK_NEAR(width, 0.27, 2e-3);
        CHECK(spread < 1e-3, "landing point moved by %.2g m within a step in the exact model", spread);
      }
}

/* The paper's plain L_des = m H v^d: end-of-step velocity equals v^d, the mean is lower by
 * tanh(lT/2)/(lT/2); this pins down what target_mean_velocity changes. */
static void test_plain_ldes(void) {
  gait_alip_params p;
  gait_alip_params_default(&p);
  p.velocity_offsets = 0;
  p.target_mean_velocity = 0;
  alip_sim s;
  start(&s, 1.0, 0.4, 0.27);
  double vd[2] = {0.8, 0.0}, v[2], spread, width;
  walk(&s, &p, vd, 40, 20, v, &spread, &width);
  double h = 0.5 * sqrt(G / 1.0) * 0.4;
  CHECK_NEAR(v[0], 0.8 * tanh(h) / h, 2e-3);
  CHECK_NEAR(s.L[0] / (M * 1.0), 0.8, 2e-3); /* the CoM velocity at the last touchdown */
}

/* Velocity offsets (velocity_offsets = 1) are the nominal orbit's CoM velocity minus v^d: on the
 * converged pure-ALIP gait v^d + offset must equal the CoM velocity at every planner step. */
static void test_velocity_offsets(void) {
  gait_alip_params p;
  gait_alip_params_default(&p);
  p.velocity_offsets = 1;
  alip_sim s;
  start(&s, 1.0, 0.4, 0.27);
  double vd[2] = {0.6, 0.1}, v[2], spread, width;
  walk(&s, &p, vd, 30, 10, v, &spread, &width);
  double worst = 0;
  for (int j = 0; j < 20; j++) {
    gait_planner_input in;
    fill_input(&s, j * 0.02, vd, &in);
    double a[4];
    CHECK(gait_alip_plan(&p, &in, a) == GAIT_OK, "plan");
    for (int d = 0; d < 2; d++) worst = fmax(worst, fabs(vd[d] + a[2 + d] - s.L[d] / (M * s.H)));
    for (int d = 0; d < 2; d++) {
      double x = s.com[d] - s.stance_foot[d];
      for (int i = 0; i < 20; i++) rk4(s.H, 0.001, &x, &s.L[d]);
      s.com[d] = s.stance_foot[d] + x;
    }
  }
  CHECK(worst < 2e-3, "offsets miss the orbit's velocity by %.3g m/s", worst);
  p.velocity_offsets = 0;
  gait_planner_input in;
  fill_input(&s, 0.1, vd, &in);
  double a[4];
  CHECK(gait_alip_plan(&p, &in, a) == GAIT_OK && a[2] == 0 && a[3] == 0, "mode 0: zero offsets");
}

/* A constant contact torque (the flat foot's centre of pressure off the sole centre, which the
 * point-foot ALIP ignores) biases the pure placement; the integral correction (velocity_offsets 2,
 * the default) removes the bias, and its state lives in the action (a_prev). */
static void test_integral_correction(void) {
  gait_alip_params p;
  gait_alip_params_default(&p);
  CHECK(p.velocity_offsets == 2, "default mode");
  const double taus[][2] = {{-25.0, 0.0}, {15.0, -8.0}, {0.0, 0.0}};
  const double vds[][2] = {{-0.5, 0.0}, {0.8, 0.2}, {0.3, -0.1}};
  for (int c = 0; c < 3; c++) {
    double v0[2], v2[2], spread, width;
    alip_sim s;
    p.velocity_offsets = 0;
    start(&s, 0.95, 0.4, 0.27);
    s.tau[0] = taus[c][0]; s.tau[1] = taus[c][1];
    walk(&s, &p, vds[c], 60, 20, v0, &spread, &width);
    p.velocity_offsets = 2;
    start(&s, 0.95, 0.4, 0.27);
    s.tau[0] = taus[c][0]; s.tau[1] = taus[c][1];
    walk(&s, &p, vds[c], 60, 20, v2, &spread, &width);
    double e0 = hypot(v0[0] - vds[c][0], v0[1] - vds[c][1]), e2 = hypot(v2[0] - vds[c][0], v2[1] - vds[c][1]);
    if (taus[c][0] != 0) CHECK(e0 > 0.05, "case %d: the torque should bias the pure ALIP (%.3f)", c, e0);
    CHECK(e2 < 5e-3, "case %d: integral leaves %.4f m/s (pure ALIP %.4f)", c, e2, e0);
    /* the correction sits in the action and within its clamp */
    CHECK(fabs(s.a_prev[2]) <= p.integral_max && fabs(s.a_prev[3]) <= p.integral_max, "clamp");
    if (taus[c][0] == 0 && taus[c][1] == 0)
      CHECK(fabs(s.a_prev[2]) < 0.02 && fabs(s.a_prev[3]) < 0.02, "no bias, no correction: %.3f %.3f",
            s.a_prev[2], s.a_prev[3]);
  }
  /* anti-windup: from standing to 1 m/s the integrator grows no faster than rate * err_max */
  {
    double v[2], spread, width, vd1[2] = {1.0, 0.0};
    alip_sim s;
    gait_alip_params_default(&p);
    start(&s, 0.95, 0.4, 0.27);
    walk(&s, &p, vd1, 2, 1, v, &spread, &width);
    CHECK(fabs(s.a_prev[2]) <= p.integral_rate * p.integral_err_max * 0.8 + 1e-9, "wound up to %.3f",
          s.a_prev[2]);
    p.integral_err_max = 10; /* without the clip the start winds it up */
    start(&s, 0.95, 0.4, 0.27);
    walk(&s, &p, vd1, 2, 1, v, &spread, &width);
    CHECK(s.a_prev[2] > 0.2, "unclipped integrator only reached %.3f", s.a_prev[2]);
    gait_alip_params_default(&p);
  }
  /* non-finite a_prev or vbar is an error only when the mode reads them */
  gait_planner_input in;
  sample_input(&in, GAIT_LEFT);
  double a[4];
  in.a_prev[2] = NAN;
  CHECK(gait_alip_plan(&p, &in, a) == GAIT_E_NONFINITE, "NaN a_prev in mode 2");
  p.velocity_offsets = 0;
  CHECK(gait_alip_plan(&p, &in, a) == GAIT_OK, "a_prev unused in mode 0");
  in.a_prev[2] = 0;
  in.vbar[1] = INFINITY;
  CHECK(gait_alip_plan(&p, &in, a) == GAIT_OK, "vbar unused in mode 0");
  p.velocity_offsets = 2;
  CHECK(gait_alip_plan(&p, &in, a) == GAIT_E_NONFINITE, "inf vbar in mode 2");
  p.velocity_offsets = 3;
  CHECK(gait_alip_params_check(&p) == GAIT_E_INVAL, "mode 3");
}

/* Recovery: a push (a jump in L) mid-walk is absorbed within a few steps. */
static void test_push_recovery(void) {
  gait_alip_params p;
  gait_alip_params_default(&p);
  p.velocity_offsets = 0;
  alip_sim s;
  start(&s, 1.0, 0.4, 0.27);
  double vd[2] = {0.5, 0.0}, v[2], spread, width;
  walk(&s, &p, vd, 10, 5, v, &spread, &width);
  s.L[0] += M * 1.0 * 0.6; /* +0.6 m/s forward, -0.3 m/s sideways */
  s.L[1] -= M * 1.0 * 0.3;
  walk(&s, &p, vd, 30, 10, v, &spread, &width);
  CHECK(fabs(v[0] - 0.5) < 2e-3 && fabs(v[1]) < 2e-3, "after a push: (%.4f, %.4f)", v[0], v[1]);
}

static void mirror(gait_planner_input *in) {
  in->stance = 1 - in->stance;
  in->cmd_v[1] = -in->cmd_v[1];
  in->vbar[1] = -in->vbar[1];
  in->yaw = -in->yaw;
  in->base_pos[1] = -in->base_pos[1];
  in->base_vel[1] = -in->base_vel[1];
  in->com[1] = -in->com[1];
  in->com_vel[1] = -in->com_vel[1];
  in->stance_foot[1] = -in->stance_foot[1];
  in->swing_foot[1] = -in->swing_foot[1];
  in->L_stance[0] = -in->L_stance[0]; /* a pseudovector: x and z flip under y -> -y */
  in->L_stance[2] = -in->L_stance[2];
}

static void sample_input(gait_planner_input *in, int stance) {
  memset(in, 0, sizeof *in);
  in->t = 0.13; in->T = 0.4; in->stance = stance; in->mass = M; in->height = 1.0;
  in->step_width = 0.27;
  in->cmd_v[0] = 0.7; in->cmd_v[1] = 0.15;
  in->yaw = 0.3;
  const double sy = stance == GAIT_LEFT ? 1 : -1;
  in->stance_foot[0] = 1.0; in->stance_foot[1] = 2.0 + 0.13 * sy; in->stance_foot[2] = 0.02;
  in->com[0] = 1.05; in->com[1] = 2.0 - 0.02 * sy; in->com[2] = 0.98;
  in->base_pos[0] = 1.07; in->base_pos[1] = 2.01; in->base_pos[2] = 1.0;
  in->L_stance[0] = -4.0; in->L_stance[1] = 30.0; in->L_stance[2] = 1.0;
}

static void test_symmetry(void) {
  gait_alip_params p;
  gait_alip_params_default(&p);
  for (int vo = 0; vo < 2; vo++)
    for (int st = 0; st < 2; st++) {
      p.velocity_offsets = vo;
      gait_planner_input in;
      sample_input(&in, st);
      double a[4], b[4];
      CHECK(gait_alip_plan(&p, &in, a) == GAIT_OK, "plan");
      /* the swing foot lands on its own side: right of the stance foot when the stance is left */
      double c = cos(in.yaw), s = sin(in.yaw);
      double sb = -s * (in.stance_foot[0] - in.base_pos[0]) + c * (in.stance_foot[1] - in.base_pos[1]);
      double side = st == GAIT_LEFT ? -1 : 1;
      CHECK(side * (a[1] - sb) >= p.min_step_y - 1e-12, "swing foot crosses: %.3f", a[1] - sb);
      mirror(&in);
      CHECK(gait_alip_plan(&p, &in, b) == GAIT_OK, "plan mirrored");
      CHECK_NEAR(b[0], a[0], 1e-12);
      CHECK_NEAR(b[1], -a[1], 1e-12);
      CHECK_NEAR(b[2], a[2], 1e-12);
      CHECK_NEAR(b[3], -a[3], 1e-12);
    }
}

/* Heading frame: rotating the whole scene (and the command) about z leaves the action unchanged. */
static void test_heading_invariance(void) {
  gait_alip_params p;
  gait_alip_params_default(&p);
  p.velocity_offsets = 1;
  gait_planner_input in;
  sample_input(&in, GAIT_RIGHT);
  in.yaw = 0;
  double a[4], b[4];
  CHECK(gait_alip_plan(&p, &in, a) == GAIT_OK, "plan");
  const double th = 1.1, c = cos(th), s = sin(th);
  double *vecs[] = {in.cmd_v, in.base_pos, in.com, in.stance_foot, in.L_stance};
  for (int i = 0; i < 5; i++) {
    double x = vecs[i][0], y = vecs[i][1];
    vecs[i][0] = c * x - s * y;
    vecs[i][1] = s * x + c * y;
  }
  in.yaw = th;
  CHECK(gait_alip_plan(&p, &in, b) == GAIT_OK, "plan rotated");
  for (int i = 0; i < 4; i++) CHECK_NEAR(b[i], a[i], 1e-12);
}

/* Turning: the pure ALIP biped walked with a heading frame that turns at wz (the command turning with
 * it, as the controller gives it). Returns the worst error over the last `last` gait cycles (two
 * steps: the sway cancels) of the mean CoM velocity, in the heading frame at the cycle's middle,
 * against a walk along the circle at v (its chord: v sin(wz T) / (wz T)) and no lateral motion, and
 * the mean lateral foot spacing in the heading frame at touchdown. use_wz 0 hides the rate from the
 * planner. */
static double walk_turning(const gait_alip_params *p, double v, double wz, int use_wz, int nsteps, int last,
                           double *width) {
  alip_sim s;
  start(&s, 1.0, 0.4, 0.27);
  const int nplan = (int)lround(s.T / 0.02), sub = 20;
  const double chord = wz != 0 ? v * sin(wz * s.T) / (wz * s.T) : v;
  double worst = 0, c_prev[2] = {0, 0};
  *width = 0;
  for (int k = 0; k < nsteps; k++) {
    const double c0[2] = {s.com[0], s.com[1]};
    double land[2] = {0, 0};
    for (int j = 0; j < nplan; j++) {
      const double t = (k * nplan + j) * 0.02, yaw = wz * t;
      const double vd[2] = {v * cos(yaw), v * sin(yaw)};
      gait_planner_input in;
      s.hist[s.nhist % 32][0] = s.com[0];
      s.hist[s.nhist % 32][1] = s.com[1];
      s.nhist++;
      fill_input(&s, j * 0.02, vd, &in);
      in.yaw = yaw;
      in.cmd_wz = use_wz ? wz : 0.0;
      double a[4];
      CHECK(gait_alip_plan(p, &in, a) == GAIT_OK, "plan");
      memcpy(s.a_prev, a, sizeof s.a_prev);
      land[0] = in.base_pos[0] + cos(yaw) * a[0] - sin(yaw) * a[1];
      land[1] = in.base_pos[1] + sin(yaw) * a[0] + cos(yaw) * a[1];
      for (int i = 0; i < sub; i++)
        for (int d = 0; d < 2; d++) {
          double x = s.com[d] - s.stance_foot[d];
          rk4t(s.H, 0.02 / sub, 0.0, &x, &s.L[d]);
          s.com[d] = s.stance_foot[d] + x;
        }
    }
    if (k >= nsteps - last && (nsteps - 1 - k) % 2 == 0) {  /* steps k-1 and k: one cycle */
      const double ym = wz * k * s.T, ye = wz * (k + 1) * s.T;
      const double vw[2] = {(s.com[0] - c_prev[0]) / (2 * s.T), (s.com[1] - c_prev[1]) / (2 * s.T)};
      const double vh[2] = {cos(ym) * vw[0] + sin(ym) * vw[1], -sin(ym) * vw[0] + cos(ym) * vw[1]};
      worst = fmax(worst, hypot(vh[0] - chord, vh[1]));
      *width += 2 * fabs(-sin(ye) * (land[0] - s.stance_foot[0]) + cos(ye) * (land[1] - s.stance_foot[1])) / last;
    }
    c_prev[0] = c0[0];
    c_prev[1] = c0[1];
    s.stance_foot[0] = land[0];
    s.stance_foot[1] = land[1];
    s.stance = 1 - s.stance;
  }
  return worst;
}

static void test_turning(void) {
  gait_alip_params p;
  gait_alip_params_default(&p);
  p.velocity_offsets = 0;
  const double cases[][2] = {{0.5, 0.25}, {0.5, -0.25}, {0.3, 0.5}, {0.0, 0.5}, {0.0, -1.0}, {1.0, 0.5}};
  for (int i = 0; i < 6; i++) {
    double w, w0;
    const double e = walk_turning(&p, cases[i][0], cases[i][1], 1, 60, 20, &w);
    const double e0 = walk_turning(&p, cases[i][0], cases[i][1], 0, 60, 20, &w0);
    printf("turning v %.2f wz %+.2f: forward speed error %.4f m/s (%.4f with the rate hidden), width %.3f m\n",
           cases[i][0], cases[i][1], e, e0, w);
    CHECK(e < 0.01, "v %.2f wz %.2f: cycle-mean velocity off by %.4f m/s", cases[i][0], cases[i][1], e);
    /* walking, the rate is what keeps it on the circle: hidden, the momentum target lags the turn */
    if (cases[i][0] > 0) CHECK(e0 > 0.03, "v %.2f wz %.2f: %.4f m/s off without the rate", cases[i][0], cases[i][1], e0);
    CHECK(fabs(w - 0.27) < 0.03, "v %.2f wz %.2f: lateral spacing %.3f m in the heading frame", cases[i][0], cases[i][1], w);
  }
  /* the integral correction (the default) keeps tracking while turning */
  gait_alip_params_default(&p);
  double w;
  const double e = walk_turning(&p, 0.5, 0.25, 1, 80, 20, &w);
  CHECK(e < 0.01 && fabs(w - 0.27) < 0.03, "default parameters, v 0.5 wz 0.25: speed error %.4f, width %.3f", e, w);
}

static void test_bad_input(void) {
  gait_alip_params p;
  gait_alip_params_default(&p);
  gait_planner_input in;
  sample_input(&in, GAIT_LEFT);
  double a[4] = {7, 7, 7, 7};
  CHECK(gait_alip_plan(NULL, &in, a) == GAIT_E_INVAL, "NULL params");
  CHECK(gait_alip_plan(&p, NULL, a) == GAIT_E_INVAL, "NULL input");
  CHECK(gait_alip_plan(&p, &in, NULL) == GAIT_E_INVAL, "NULL output");
  gait_alip_params_default(NULL); /* must not crash */
  /* NaN or inf in any field the planner reads */
  double *fields[] = {&in.t, &in.T, &in.mass, &in.step_width, &in.yaw, &in.cmd_wz, &in.cmd_v[0], &in.cmd_v[1],
                      &in.base_pos[0], &in.base_pos[1], &in.com[0], &in.com[1], &in.com[2],
                      &in.stance_foot[0], &in.stance_foot[1], &in.stance_foot[2], &in.L_stance[0],
                      &in.L_stance[1]};
  for (size_t i = 0; i < sizeof fields / sizeof fields[0]; i++) {
    double keep = *fields[i];
    *fields[i] = i % 2 ? NAN : INFINITY;
    CHECK(gait_alip_plan(&p, &in, a) == GAIT_E_NONFINITE, "non-finite field %zu", i);
    *fields[i] = keep;
  }
  CHECK(a[0] == 7 && a[1] == 7 && a[2] == 7 && a[3] == 7, "output untouched on error");
  in.stance = 2;
  CHECK(gait_alip_plan(&p, &in, a) == GAIT_E_INVAL, "stance 2");
  in.stance = GAIT_LEFT;
  in.T = 0;
  CHECK(gait_alip_plan(&p, &in, a) == GAIT_E_INVAL, "T = 0");
  in.T = 0.4;
  in.mass = -1;
  CHECK(gait_alip_plan(&p, &in, a) == GAIT_E_INVAL, "negative mass");
  in.mass = M;
  double z = in.com[2];
  in.com[2] = in.stance_foot[2] + 0.1;
  CHECK(gait_alip_plan(&p, &in, a) == GAIT_E_INVAL, "CoM on the ground");
  in.com[2] = z;
  in.step_width = -0.1; /* p.step_width 0: the input's is used */
  CHECK(gait_alip_plan(&p, &in, a) == GAIT_E_INVAL, "negative step width");
  in.step_width = 0.27;
  CHECK(a[0] == 7, "output untouched on error");
  in.t = 0.55; /* late touchdown: horizon clamps to zero, still a valid placement */
  CHECK(gait_alip_plan(&p, &in, a) == GAIT_OK && isfinite(a[0]), "late in the step");
  /* unused fields may hold anything */
  in.x[0] = NAN;
  in.L_com[0] = NAN;
  CHECK(gait_alip_plan(&p, &in, a) == GAIT_OK, "unused fields are not read");
}

/* Parameters are checked once, by gait_alip_params_check: each bad value alone is refused. */
static void test_params_check(void) {
  gait_alip_params p;
  gait_alip_params_default(&p);
  CHECK(gait_alip_params_check(&p) == GAIT_OK, "defaults");
  CHECK(gait_alip_params_check(NULL) == GAIT_E_INVAL, "NULL");
  double *fields[] = {&p.step_width, &p.max_step_x, &p.max_step_y, &p.min_step_y, &p.gravity, &p.min_height,
                      &p.vbar_gain, &p.integral_rate, &p.integral_max, &p.integral_err_max, &p.planner_dt};
  for (size_t i = 0; i < sizeof fields / sizeof fields[0]; i++) {
    double keep = *fields[i];
    *fields[i] = i % 2 ? NAN : INFINITY;
    CHECK(gait_alip_params_check(&p) == GAIT_E_INVAL, "non-finite param %zu", i);
    *fields[i] = keep;
  }
  CHECK(gait_alip_params_check(&p) == GAIT_OK, "restored");
  struct { double *f, v; const char *what; } bad[] = {
    {&p.gravity, 0, "g = 0"}, {&p.min_height, 0, "min_height 0"}, {&p.max_step_x, 0, "max_step_x 0"},
    {&p.max_step_y, -0.1, "max_step_y < 0"}, {&p.min_step_y, -0.01, "min_step_y < 0"},
    {&p.min_step_y, 0.6, "inner limit at the outer"}, {&p.vbar_gain, -1, "vbar_gain < 0"},
    {&p.integral_rate, -1, "integral_rate < 0"}, {&p.integral_max, -0.1, "integral_max < 0"},
    {&p.planner_dt, 0, "planner_dt 0"}, {&p.integral_err_max, 0, "integral_err_max 0"},
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    double keep = *bad[i].f;
    *bad[i].f = bad[i].v;
    CHECK(gait_alip_params_check(&p) == GAIT_E_INVAL, "%s accepted", bad[i].what);
    *bad[i].f = keep;
  }
  /* the integrator's settings matter only to velocity_offsets 2 */
  p.velocity_offsets = 1;
  p.planner_dt = 0;
  p.integral_rate = -1;
  CHECK(gait_alip_params_check(&p) == GAIT_OK, "integrator settings checked in mode 1");
  p.velocity_offsets = -1;
  CHECK(gait_alip_params_check(&p) == GAIT_E_INVAL, "mode -1");
}

/* Clamping: an absurd momentum gives a placement within reach, not a runaway. */
static void test_limits(void) {
  gait_alip_params p;
  gait_alip_params_default(&p);
  gait_planner_input in;
  sample_input(&in, GAIT_LEFT);
  in.yaw = 0;
  in.L_stance[1] = 1e4;
  in.L_stance[0] = 1e4;
  double a[4];
  CHECK(gait_alip_plan(&p, &in, a) == GAIT_OK, "plan");
  /* landing minus predicted CoM is clamped: |a - (CoM(T) - base)| within the limits */
  double H = in.com[2] - in.stance_foot[2], xT, LT, yT, LyT;
  gait_alip_flow(M, H, G, in.T - in.t, in.com[0] - in.stance_foot[0], in.L_stance[1], &xT, &LT);
  gait_alip_flow(M, H, G, in.T - in.t, in.com[1] - in.stance_foot[1], -in.L_stance[0], &yT, &LyT);
  double land_x = in.stance_foot[0] + xT, land_y = in.stance_foot[1] + yT; /* predicted CoM */
  CHECK_NEAR(in.base_pos[0] + a[0] - land_x, p.max_step_x, 1e-9);
  double ly = in.base_pos[1] + a[1] - land_y;
  CHECK(fabs(ly) <= p.max_step_y + 1e-9, "lateral %.3f", ly);
}

static void test_no_alloc(void) {
  gait_alip_params p;
  gait_alip_params_default(&p);
  gait_planner_input in;
  sample_input(&in, GAIT_LEFT);
  double a[4];
  alloc_count_begin();
  for (int i = 0; i < 1000; i++) gait_alip_plan(&p, &in, a);
  long n = alloc_count_end();
  CHECK(n == 0, "%ld allocations", n);
}

int main(void) {
  test_flow_matches_integration();
  test_periodic_gait();
  test_plain_ldes();
  test_velocity_offsets();
  test_push_recovery();
  test_integral_correction();
  test_symmetry();
  test_heading_invariance();
  test_turning();
  test_bad_input();
  test_params_check();
  test_limits();
  test_no_alloc();
  return test_report("test_alip");
}
