/* Minimum-jerk quintics and the swing-foot trajectory. */
#include <math.h>
#include <string.h>
#include "gait/minjerk.h"
#include "gait/status.h"
#include "testlib.h"

static void test_quintic_boundaries(void) {
  gait_quintic q;
  const double T = 0.37, p0 = 0.2, v0 = -1.1, a0 = 3.0, p1 = -0.4, v1 = 0.7, a1 = -2.5;
  CHECK(gait_quintic_fit(&q, T, p0, v0, a0, p1, v1, a1) == GAIT_OK, "fit");
  double p, v, a;
  CHECK(gait_quintic_eval(&q, 0, &p, &v, &a) == GAIT_OK, "eval 0");
  CHECK_NEAR(p, p0, 1e-12);
  CHECK_NEAR(v, v0, 1e-12);
  CHECK_NEAR(a, a0, 1e-12);
  CHECK(gait_quintic_eval(&q, T, &p, &v, &a) == GAIT_OK, "eval T");
  CHECK_NEAR(p, p1, 1e-10);
  CHECK_NEAR(v, v1, 1e-9);
  CHECK_NEAR(a, a1, 1e-8);
  /* clamped outside [0, T] */
  double pc;
  gait_quintic_eval(&q, T + 5, &pc, NULL, NULL);
  CHECK_NEAR(pc, p1, 1e-10);
  gait_quintic_eval(&q, -1, &pc, NULL, NULL);
  CHECK_NEAR(pc, p0, 1e-12);
  /* velocity and acceleration are the derivatives of position (central differences) */
  const double h = 1e-6;
  for (double t = 0.01; t < T - 0.01; t += 0.013) {
    double pm, pp, vm, vp;
    gait_quintic_eval(&q, t - h, &pm, &vm, NULL);
    gait_quintic_eval(&q, t + h, &pp, &vp, NULL);
    gait_quintic_eval(&q, t, NULL, &v, &a);
    CHECK_NEAR((pp - pm) / (2 * h), v, 1e-6);
    CHECK_NEAR((vp - vm) / (2 * h), a, 1e-5);
  }
}

/* A rest-to-rest minimum-jerk move peaks at 15/8 of its mean velocity, at mid-time. */
static void test_rest_to_rest_peak(void) {
  gait_quintic q;
  const double D = 0.45, T = 0.4;
  CHECK(gait_quintic_fit(&q, T, 1.0, 0, 0, 1.0 + D, 0, 0) == GAIT_OK, "fit");
  double vmax = 0, tmax = -1;
  for (int i = 0; i <= 4000; i++) {
    double t = T * i / 4000.0, v;
    gait_quintic_eval(&q, t, NULL, &v, NULL);
    if (v > vmax) { vmax = v; tmax = t; }
  }
  CHECK_NEAR(vmax / (D / T), 1.875, 1e-9);
  CHECK_NEAR(tmax, T / 2, 1e-12);
  double p;
  gait_quintic_eval(&q, T / 2, &p, NULL, NULL);
  CHECK_NEAR(p, 1.0 + D / 2, 1e-12); /* symmetric about the midpoint */
}

static void check_continuous(const gait_swing *before, const gait_swing *after, double t, const char *what) {
  double p0[3], v0[3], a0[3], p1[3], v1[3], a1[3];
  gait_swing_eval(before, t, p0, v0, a0);
  gait_swing_eval(after, t, p1, v1, a1);
  for (int i = 0; i < 3; i++) {
    CHECK(fabs(p0[i] - p1[i]) < 1e-12, "%s: position jumps on axis %d by %g", what, i, p1[i] - p0[i]);
    CHECK(fabs(v0[i] - v1[i]) < 1e-9, "%s: velocity jumps on axis %d by %g", what, i, v1[i] - v0[i]);
    CHECK(fabs(a0[i] - a1[i]) < 1e-7, "%s: acceleration jumps on axis %d by %g", what, i, a1[i] - a0[i]);
  }
}

/* Samples the whole swing finely: no step in p, v or a larger than its neighbours allow. */
static void check_smooth(const gait_swing *s, double from, const char *what) {
  const int n = 20000;
  double pp[3], vp[3], ap[3];
  gait_swing_eval(s, from, pp, vp, ap);
  const double dt = (s->T - from) / n;
  double worst_p = 0, worst_v = 0;
  for (int k = 1; k <= n; k++) {
    double p[3], v[3], a[3];
    gait_swing_eval(s, from + k * dt, p, v, a);
    for (int i = 0; i < 3; i++) {
      /* trapezoid of the derivative predicts the step to O(dt^3) */
      double ep = fabs(p[i] - pp[i] - 0.5 * (v[i] + vp[i]) * dt);
      double ev = fabs(v[i] - vp[i] - 0.5 * (a[i] + ap[i]) * dt);
      if (ep > worst_p) worst_p = ep;
      if (ev > worst_v) worst_v = ev;
      pp[i] = p[i]; vp[i] = v[i]; ap[i] = a[i];
    }
  }
  CHECK(worst_p < 1e-9, "%s: position not the integral of velocity (%g)", what, worst_p);
  CHECK(worst_v < 1e-6, "%s: velocity not the integral of acceleration (%g)", what, worst_v);
}

static void test_swing(void) {
  gait_swing s;
  const double T = 0.4, apex = 0.12;
  const double p0[3] = {0.1, 0.15, 0.02}, tgt[3] = {0.45, 0.05, 0.06};
  CHECK(gait_swing_start(&s, T, apex, p0, tgt) == GAIT_OK, "start");
  double p[3], v[3], a[3];
  gait_swing_eval(&s, 0, p, v, a);
  for (int i = 0; i < 3; i++) {
    CHECK_NEAR(p[i], p0[i], 1e-12);
    CHECK_NEAR(v[i], 0, 1e-12);
    CHECK_NEAR(a[i], 0, 1e-12);
  }
  gait_swing_eval(&s, T, p, v, a);
  for (int i = 0; i < 3; i++) {
    CHECK_NEAR(p[i], tgt[i], 1e-10);
    CHECK_NEAR(v[i], 0, 1e-9);
    CHECK_NEAR(a[i], 0, 1e-7);
  }
  /* apex: at mid-step, `apex` above the start/end line, and the highest point */
  const double zline = 0.5 * (p0[2] + tgt[2]);
  gait_swing_eval(&s, T / 2, p, v, NULL);
  CHECK_NEAR(p[2], zline + apex, 1e-12);
  CHECK_NEAR(v[2], 0, 1e-12);
  double zmax = -1;
  for (int k = 0; k <= 1000; k++) {
    gait_swing_eval(&s, T * k / 1000.0, p, NULL, NULL);
    if (p[2] > zmax) zmax = p[2];
  }
  CHECK_NEAR(zmax, zline + apex, 1e-12);
  /* x and y are at their midpoints at mid-step */
  gait_swing_eval(&s, T / 2, p, NULL, NULL);
  CHECK_NEAR(p[0], 0.5 * (p0[0] + tgt[0]), 1e-12);
  CHECK_NEAR(p[1], 0.5 * (p0[1] + tgt[1]), 1e-12);
  check_smooth(&s, 0, "plain swing");
  /* continuity across the up/down join */
  double pm[3], vm[3], am[3], pq[3], vq[3], aq[3];
  gait_swing_eval(&s, T / 2 - 1e-9, pm, vm, am);
  gait_swing_eval(&s, T / 2 + 1e-9, pq, vq, aq);
  CHECK(fabs(pm[2] - pq[2]) < 1e-12 && fabs(vm[2] - vq[2]) < 1e-7 && fabs(am[2] - aq[2]) < 1e-5,
        "z jumps at mid-step");
}

static void test_retarget(void) {
  const double T = 0.4, apex = 0.1;
  const double p0[3] = {0, 0.2, 0}, tgt[3] = {0.3, 0.25, 0};
  const double times[] = {0.05, 0.2, 0.31}; /* before, at and after mid-step */
  for (int k = 0; k < 3; k++) {
    gait_swing s, old;
    gait_swing_start(&s, T, apex, p0, tgt);
    old = s;
    const double t = times[k], tgt2[3] = {0.5, 0.1, 0.03};
    CHECK(gait_swing_retarget(&s, t, tgt2) == GAIT_OK, "retarget at %g", t);
    check_continuous(&old, &s, t, "retarget");
    check_smooth(&s, t, "retargeted swing");
    double p[3], v[3], a[3];
    gait_swing_eval(&s, T, p, v, a);
    for (int i = 0; i < 3; i++) {
      CHECK_NEAR(p[i], tgt2[i], 1e-9);
      CHECK_NEAR(v[i], 0, 1e-7);
      CHECK_NEAR(a[i], 0, 1e-4);
    }
    /* a second re-plan to the same target leaves the curve as it was */
    gait_swing same = s;
    CHECK(gait_swing_retarget(&same, t + 0.03, tgt2) == GAIT_OK, "same target");
    for (double u = t + 0.03; u <= T; u += 0.01) check_continuous(&s, &same, u, "same-target re-plan");
  }
  /* the apex still holds when re-targeted before mid-step */
  gait_swing s;
  gait_swing_start(&s, T, apex, p0, tgt);
  const double tgt3[3] = {0.2, 0.3, 0.04};
  gait_swing_retarget(&s, 0.08, tgt3);
  double p[3];
  gait_swing_eval(&s, T / 2, p, NULL, NULL);
  CHECK_NEAR(p[2], 0.5 * (p0[2] + tgt3[2]) + apex, 1e-12);
}

static void test_bad_input(void) {
  gait_quintic q;
  CHECK(gait_quintic_fit(&q, 0, 0, 0, 0, 1, 0, 0) == GAIT_E_INVAL, "T = 0");
  CHECK(gait_quintic_fit(&q, -1, 0, 0, 0, 1, 0, 0) == GAIT_E_INVAL, "T < 0");
  CHECK(gait_quintic_fit(&q, NAN, 0, 0, 0, 1, 0, 0) == GAIT_E_NONFINITE, "T NaN");
  CHECK(gait_quintic_fit(&q, 1, 0, 0, 0, NAN, 0, 0) == GAIT_E_NONFINITE, "p1 NaN");
  CHECK(gait_quintic_fit(&q, 1, 0, INFINITY, 0, 1, 0, 0) == GAIT_E_NONFINITE, "v0 inf");
  CHECK(gait_quintic_fit(NULL, 1, 0, 0, 0, 1, 0, 0) == GAIT_E_INVAL, "NULL");
  CHECK(gait_quintic_fit(&q, 1, 0, 0, 0, 1, 0, 0) == GAIT_OK, "good fit");
  double p = 42;
  CHECK(gait_quintic_eval(&q, NAN, &p, NULL, NULL) == GAIT_E_NONFINITE && p == 42, "eval NaN t");
  CHECK(gait_quintic_eval(NULL, 0, &p, NULL, NULL) == GAIT_E_INVAL, "eval NULL");
  gait_quintic zero;
  memset(&zero, 0, sizeof zero);
  CHECK(gait_quintic_eval(&zero, 0, &p, NULL, NULL) == GAIT_E_INVAL, "eval of an unfitted quintic");

  gait_swing s;
  const double a[3] = {0, 0, 0}, b[3] = {0.3, 0, 0}, nanv[3] = {0, NAN, 0};
  CHECK(gait_swing_start(&s, 0, 0.1, a, b) == GAIT_E_INVAL, "swing T = 0");
  CHECK(gait_swing_start(&s, 0.4, -0.1, a, b) == GAIT_E_INVAL, "negative apex");
  CHECK(gait_swing_start(&s, 0.4, 0.1, a, nanv) == GAIT_E_NONFINITE, "NaN target");
  CHECK(gait_swing_start(&s, NAN, 0.1, a, b) == GAIT_E_NONFINITE, "NaN T");
  CHECK(gait_swing_start(&s, 0.4, 0.1, NULL, b) == GAIT_E_INVAL, "NULL start");
  CHECK(gait_swing_start(&s, 0.4, 0.1, a, b) == GAIT_OK, "good swing");
  gait_swing keep = s;
  CHECK(gait_swing_retarget(&s, 0.4, b) == GAIT_E_INVAL, "retarget at T");
  CHECK(gait_swing_retarget(&s, -0.1, b) == GAIT_E_INVAL, "retarget before start");
  CHECK(gait_swing_retarget(&s, 0.1, nanv) == GAIT_E_NONFINITE, "retarget to NaN");
  CHECK(gait_swing_retarget(&s, NAN, b) == GAIT_E_NONFINITE, "retarget at NaN");
  CHECK(memcmp(&keep, &s, sizeof s) == 0, "a rejected retarget changed the swing");
  double pv[3];
  CHECK(gait_swing_eval(&s, NAN, pv, NULL, NULL) == GAIT_E_NONFINITE, "swing eval NaN");
}

static void test_no_alloc(void) {
  gait_swing s;
  const double a[3] = {0, 0, 0}, b[3] = {0.3, 0.1, 0};
  alloc_count_begin();
  gait_swing_start(&s, 0.4, 0.1, a, b);
  double p[3], v[3], acc[3];
  for (int k = 0; k < 400; k++) {
    gait_swing_eval(&s, k * 1e-3, p, v, acc);
    if (k == 200) gait_swing_retarget(&s, k * 1e-3, b);
  }
  long n = alloc_count_end();
  CHECK(n == 0, "%ld allocations in the swing trajectory", n);
}

int main(void) {
  test_quintic_boundaries();
  test_rest_to_rest_peak();
  test_swing();
  test_retarget();
  test_bad_input();
  test_no_alloc();
  return test_report("test_minjerk");
}
