/* Minimum-jerk (quintic) trajectories and the swing-foot trajectory. C99, no allocation. */
#include <math.h>
#include <stddef.h>
#include "gait/minjerk.h"
#include "gait/status.h"

static int finite3(const double v[3]) { return isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]); }

/* Fits on [t0, t0 + T]; arguments already validated. */
static void fit_at(gait_quintic *q, double t0, double T, double p0, double v0, double a0,
                   double p1, double v1, double a1) {
  /* Residuals left after the part fixed by the start state, then the closed-form solution of
   * the 3x3 system for c3..c5. */
  const double h = p1 - p0 - v0 * T - 0.5 * a0 * T * T;
  const double dv = v1 - v0 - a0 * T;
  const double da = a1 - a0;
  const double T2 = T * T, T3 = T2 * T;
  q->c[0] = p0;
  q->c[1] = v0;
  q->c[2] = 0.5 * a0;
  q->c[3] = (10.0 * h - 4.0 * dv * T + 0.5 * da * T2) / T3;
  q->c[4] = (-15.0 * h + 7.0 * dv * T - da * T2) / (T3 * T);
  q->c[5] = (6.0 * h - 3.0 * dv * T + 0.5 * da * T2) / (T3 * T2);
  q->T = T;
  q->t0 = t0;
}

int gait_quintic_fit(gait_quintic *q, double T, double p0, double v0, double a0,
                     double p1, double v1, double a1) {
  if (!q) return GAIT_E_INVAL;
  if (!isfinite(T) || !isfinite(p0) || !isfinite(v0) || !isfinite(a0) || !isfinite(p1) ||
      !isfinite(v1) || !isfinite(a1))
    return GAIT_E_NONFINITE;
  if (!(T > 0)) return GAIT_E_INVAL;
  fit_at(q, 0.0, T, p0, v0, a0, p1, v1, a1);
  return GAIT_OK;
}

static void eval_raw(const gait_quintic *q, double t, double *p, double *v, double *a) {
  double s = t - q->t0;
  if (s < 0) s = 0;
  if (s > q->T) s = q->T;
  const double *c = q->c;
  if (p) *p = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))));
  if (v) *v = c[1] + s * (2 * c[2] + s * (3 * c[3] + s * (4 * c[4] + s * 5 * c[5])));
  if (a) *a = 2 * c[2] + s * (6 * c[3] + s * (12 * c[4] + s * 20 * c[5]));
}

int gait_quintic_eval(const gait_quintic *q, double t, double *p, double *v, double *a) {
  if (!q) return GAIT_E_INVAL;
  if (!isfinite(t)) return GAIT_E_NONFINITE;
  if (!(q->T > 0)) return GAIT_E_INVAL; /* never fitted */
  eval_raw(q, t, p, v, a);
  return GAIT_OK;
}

/* z: up to the apex over the first half, down over the second, at rest at both ends and at
 * the apex, so p, v and a are continuous at mid-step. Re-plans from the state at t. */
static void plan_z(gait_swing *s, double t, double z, double vz, double az) {
  const double mid = 0.5 * s->T;
  const double zapex = 0.5 * (s->p0[2] + s->target[2]) + s->apex;
  if (t < mid) {
    fit_at(&s->z_up, t, mid - t, z, vz, az, zapex, 0, 0);
    fit_at(&s->z_down, mid, s->T - mid, zapex, 0, 0, s->target[2], 0, 0);
  } else {
    fit_at(&s->z_down, t, s->T - t, z, vz, az, s->target[2], 0, 0);
  }
}

int gait_swing_start(gait_swing *s, double T, double apex, const double p0[3], const double target[3]) {
  if (!s || !p0 || !target) return GAIT_E_INVAL;
  if (!isfinite(T) || !isfinite(apex) || !finite3(p0) || !finite3(target)) return GAIT_E_NONFINITE;
  if (!(T > 0) || apex < 0) return GAIT_E_INVAL;
  s->T = T;
  s->apex = apex;
  for (int i = 0; i < 3; i++) {
    s->p0[i] = p0[i];
    s->target[i] = target[i];
  }
  fit_at(&s->x, 0, T, p0[0], 0, 0, target[0], 0, 0);
  fit_at(&s->y, 0, T, p0[1], 0, 0, target[1], 0, 0);
  plan_z(s, 0, p0[2], 0, 0);
  return GAIT_OK;
}

static void swing_eval_raw(const gait_swing *s, double t, double p[3], double v[3], double a[3]) {
  double px, vx, ax, py, vy, ay, pz, vz, az;
  if (t < 0) t = 0;
  if (t > s->T) t = s->T;
  eval_raw(&s->x, t, &px, &vx, &ax);
  eval_raw(&s->y, t, &py, &vy, &ay);
  eval_raw(t < 0.5 * s->T ? &s->z_up : &s->z_down, t, &pz, &vz, &az);
  if (p) { p[0] = px; p[1] = py; p[2] = pz; }
  if (v) { v[0] = vx; v[1] = vy; v[2] = vz; }
  if (a) { a[0] = ax; a[1] = ay; a[2] = az; }
}

int gait_swing_retarget(gait_swing *s, double t, const double target[3]) {
  if (!s || !target) return GAIT_E_INVAL;
  if (!isfinite(t) || !finite3(target)) return GAIT_E_NONFINITE;
  if (!(s->T > 0) || !(t >= 0) || !(t < s->T)) return GAIT_E_INVAL;
  double p[3], v[3], a[3];
  swing_eval_raw(s, t, p, v, a);
  for (int i = 0; i < 3; i++) s->target[i] = target[i];
  const double rest = s->T - t;
  fit_at(&s->x, t, rest, p[0], v[0], a[0], target[0], 0, 0);
  fit_at(&s->y, t, rest, p[1], v[1], a[1], target[1], 0, 0);
  plan_z(s, t, p[2], v[2], a[2]);
  return GAIT_OK;
}

int gait_swing_eval(const gait_swing *s, double t, double p[3], double v[3], double a[3]) {
  if (!s) return GAIT_E_INVAL;
  if (!isfinite(t)) return GAIT_E_NONFINITE;
  if (!(s->T > 0)) return GAIT_E_INVAL;
  swing_eval_raw(s, t, p, v, a);
  return GAIT_OK;
}
