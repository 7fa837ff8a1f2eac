/* ALIP foot placement (Gong & Grizzle 2022). Each horizontal plane is a linear pendulum in
 * (x_c, L): x_c' = L/(m H), L' = m g x_c, so with l = sqrt(g/H) the flow over dt is
 *   x_c(dt) = cosh(l dt) x_c + sinh(l dt)/(m H l) L,   L(dt) = m H l sinh(l dt) x_c + cosh(l dt) L.
 * L about the contact is (nearly) continuous through touchdown when both soles are at the same
 * height, so the predicted end-of-step L is also the next step's initial L; the landing point then
 * sets the next step's initial x_c, and with it the next step's end-of-step L. */
#include <math.h>
#include <stddef.h>
#include "gait/planner.h"
#include "gait/status.h"

void gait_alip_params_default(gait_alip_params *p) {
  if (!p) return;
  p->step_width = 0.0;
  p->max_step_x = 0.5;
  p->max_step_y = 0.6;
  p->min_step_y = 0.12;
  p->gravity = 9.81;
  p->min_height = 0.3;
  p->target_mean_velocity = 1;
  p->velocity_offsets = 2;
  p->vbar_gain = 0.0;
  p->integral_rate = 1.0;
  p->integral_max = 0.4;
  p->integral_err_max = 0.1;
  p->planner_dt = 0.02;
}

int gait_alip_flow(double m, double H, double g, double dt, double x, double L, double *x_out,
                   double *L_out) {
  if (!x_out || !L_out) return GAIT_E_INVAL;
  if (!isfinite(m) || !isfinite(H) || !isfinite(g) || !isfinite(dt) || !isfinite(x) || !isfinite(L))
    return GAIT_E_NONFINITE;
  if (!(m > 0) || !(H > 0) || !(g > 0) || dt < 0) return GAIT_E_INVAL;
  double l = sqrt(g / H), c = cosh(l * dt), s = sinh(l * dt), mHl = m * H * l;
  *x_out = c * x + s / mHl * L;
  *L_out = mHl * s * x + c * L;
  return GAIT_OK;
}

static int finite_n(const double *v, int n) {
  for (int i = 0; i < n; i++)
    if (!isfinite(v[i])) return 0;
  return 1;
}

static double clampd(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

int gait_alip_params_check(const gait_alip_params *p) {
  if (!p) return GAIT_E_INVAL;
  const double pd[] = {p->step_width, p->max_step_x, p->max_step_y, p->min_step_y, p->gravity,
                       p->min_height, p->vbar_gain, p->integral_rate, p->integral_max,
                       p->planner_dt, p->integral_err_max};
  const int integral = p->velocity_offsets == 2;
  if (!finite_n(pd, (int)(sizeof pd / sizeof pd[0]))) return GAIT_E_INVAL;
  if (!(p->gravity > 0) || !(p->min_height > 0) || !(p->max_step_x > 0) || !(p->max_step_y > 0) ||
      p->min_step_y < 0 || p->min_step_y >= p->max_step_y || p->vbar_gain < 0 ||
      p->velocity_offsets < 0 || p->velocity_offsets > 2 ||
      (integral && (p->integral_rate < 0 || p->integral_max < 0 || !(p->planner_dt > 0) ||
                    !(p->integral_err_max > 0))))
    return GAIT_E_INVAL;
  return GAIT_OK;
}

/* world -> heading frame (world axes rotated by the base yaw): cy = cos(yaw), sy = sin(yaw) */
static void to_heading(double cy, double sy, double x, double y, double out[2]) {
  out[0] = cy * x + sy * y;
  out[1] = -sy * x + cy * y;
}

/* The velocity the momentum target is built from (vt, heading frame): v^d, plus the integral
 * correction integ (velocity_offsets 2) and the proportional one (vbar_gain). */
static void velocity_target(const gait_alip_params *p, const gait_planner_input *in, double cy, double sy,
                            const double vd[2], double vt[2], double integ[2]) {
  const int integral = p->velocity_offsets == 2;
  vt[0] = vd[0];
  vt[1] = vd[1];
  integ[0] = integ[1] = 0.0;
  if (!(p->vbar_gain > 0 || integral)) return;
  double vb[2], vc[2] = {vd[0], vd[1]};
  to_heading(cy, sy, in->vbar[0], in->vbar[1], vb);
  if (in->cmd_wz != 0) {
    /* vbar is the mean over the last step: compare it with the command of its middle, half a step's
     * turn back (the heading frame turns with the command) */
    const double b = -0.5 * in->cmd_wz * in->T, cb = cos(b), sb = sin(b);
    vc[0] = cb * vd[0] - sb * vd[1];
    vc[1] = sb * vd[0] + cb * vd[1];
  }
  for (int k = 0; k < 2; k++) {
    if (integral) { /* the previous offsets are the integrator's state; the clipped error keeps
                     * a start or a speed change from winding it up */
      double e = clampd(vc[k] - vb[k], -p->integral_err_max, p->integral_err_max);
      integ[k] = clampd(in->a_prev[2 + k] + p->integral_rate * p->planner_dt * e, -p->integral_max,
                        p->integral_max);
    }
    vt[k] += integ[k] + p->vbar_gain * (vc[k] - vb[k]);
  }
}

int gait_alip_plan(const gait_alip_params *p, const gait_planner_input *in, double a[4]) {
  if (!p || !in || !a) return GAIT_E_INVAL;
  const double sc[] = {in->t, in->T, in->mass, in->step_width, in->yaw, in->cmd_wz};
  const int integral = p->velocity_offsets == 2;
  const int need_vbar = p->vbar_gain > 0 || integral;
  if ((need_vbar && !finite_n(in->vbar, 2)) || (integral && !finite_n(in->a_prev + 2, 2)) ||
      !finite_n(sc, 6) ||
      !finite_n(in->cmd_v, 2) || !finite_n(in->base_pos, 3) ||
      !finite_n(in->com, 3) || !finite_n(in->stance_foot, 3) || !finite_n(in->L_stance, 3))
    return GAIT_E_NONFINITE;
  if (!(in->T > 0) || !(in->mass > 0) || (in->stance != GAIT_LEFT && in->stance != GAIT_RIGHT))
    return GAIT_E_INVAL;
  const double W = p->step_width > 0 ? p->step_width : in->step_width;
  if (!(W >= 0)) return GAIT_E_INVAL;
  const double m = in->mass, g = p->gravity, T = in->T;
  const double H = in->com[2] - in->stance_foot[2];
  if (!(H >= p->min_height)) return GAIT_E_INVAL;
  const double l = sqrt(g / H), mH = m * H;

  /* the ALIP state of each plane in the heading frame */
  const double cy = cos(in->yaw), sy = sin(in->yaw);
  double xc[2], Lh[2], vd[2], vt[2], integ[2], stance_rel_base[2];
  to_heading(cy, sy, in->com[0] - in->stance_foot[0], in->com[1] - in->stance_foot[1], xc);
  to_heading(cy, sy, in->L_stance[0], in->L_stance[1], Lh);
  const double L[2] = {Lh[1], -Lh[0]}; /* per plane, signed like m H v */
  to_heading(cy, sy, in->cmd_v[0], in->cmd_v[1], vd);
  velocity_target(p, in, cy, sy, vd, vt, integ);
  to_heading(cy, sy, in->stance_foot[0] - in->base_pos[0], in->stance_foot[1] - in->base_pos[1], stance_rel_base);

  /* end-of-step velocity of the periodic gait with mean velocity v^d: the LIP speed profile is
   * cosh(l (t - T/2)) / cosh(l T/2) times it, whose mean over a step is tanh(lT/2)/(lT/2) */
  const double half = 0.5 * l * T, th = tanh(half);
  const double kappa = p->target_mean_velocity ? half / th : 1.0;
  /* next step's stance is the current swing foot; at its end the CoM moves towards the following
   * foot: left (+y) when the next stance is the right foot */
  const double sigma = in->stance == GAIT_LEFT ? 1.0 : -1.0;
  const double lat = 0.5 * W * l * th; /* end-of-step lateral speed of the zero-velocity gait */
  double L_des[2] = {mH * kappa * vt[0], mH * (kappa * vt[1] + sigma * lat)};

  const double tau = in->t < T ? T - in->t : 0.0;
  if (in->cmd_wz != 0) {
    /* turning: the next step's target momentum is meant in the heading frame at its end, which the
     * command turns by wz (tau + T) from now; in this frame it is that much rotated (per-plane
     * (L_y, -L_x) rotates as a vector) */
    const double b = in->cmd_wz * (tau + T), cb = cos(b), sb = sin(b), l0 = L_des[0];
    L_des[0] = cb * l0 - sb * L_des[1];
    L_des[1] = sb * l0 + cb * L_des[1];
  }
  const double cT = cosh(l * T), sT = sinh(l * T);
  double land[2]; /* landing point relative to the stance foot, heading frame */
  for (int k = 0; k < 2; k++) {
    double xT, LT;
    int rc = gait_alip_flow(m, H, g, tau, xc[k], L[k], &xT, &LT);
    if (rc) return rc;
    /* next step: L_end = m H l sinh(lT) x0 + cosh(lT) LT with x0 = CoM(T) - landing */
    double r = (cT * LT - L_des[k]) / (mH * l * sT); /* landing minus CoM at touchdown */
    r = k == 0 ? clampd(r, -p->max_step_x, p->max_step_x) : clampd(r, -p->max_step_y, p->max_step_y);
    land[k] = xT + r;
  }
  /* the swing foot (left when stance is right) stays on its own side of the stance foot */
  if (in->stance == GAIT_RIGHT && land[1] < p->min_step_y) land[1] = p->min_step_y;
  if (in->stance == GAIT_LEFT && land[1] > -p->min_step_y) land[1] = -p->min_step_y;

  double off[2] = {integ[0], integ[1]};
  if (p->velocity_offsets == 1) {
    double t = in->t < 0 ? 0 : (in->t > T ? T : in->t);
    double shape = cosh(l * (t - 0.5 * T)) / cosh(half);
    /* zero-velocity lateral sway of this step: towards the stance foot first, away at the end */
    double lat_now = sigma * 0.5 * W * l * sinh(l * (0.5 * T - t)) / cosh(half);
    off[0] = kappa * vd[0] * shape - vd[0];
    off[1] = kappa * vd[1] * shape + lat_now - vd[1];
  }
  const double res[4] = {stance_rel_base[0] + land[0], stance_rel_base[1] + land[1], off[0], off[1]};
  if (!finite_n(res, 4)) return GAIT_E_NONFINITE;
  for (int i = 0; i < 4; i++) a[i] = res[i];
  return GAIT_OK;
}
