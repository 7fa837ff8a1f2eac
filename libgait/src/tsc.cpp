// Task-space QP: build dense blocks with Eigen (fixed sizes, no heap) in the full layout, gather the
// contact state's part into its generated CSC pattern, update that state's generated solver and
// solve warm-started from the last tick (across a change of state, from the last solution mapped
// into the new pattern).
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <new>
#include <Eigen/Dense>
#include "tsc.h"
#include "gait/status.h"
#include "osqp.h"
#include "tsc_pattern.h"
#include "tsc_workspaces.h"

namespace {
constexpr int NV = GAIT_NV, NF = 3 * GAIT_NPT, NX = NV + NF;
constexpr int ROW_DYN = 0, ROW_EQ = 6, ROW_FOOT = 10, ROW_FRIC = 22, ROW_FBOX = 54, ROW_TAU = 78;
constexpr int NC = ROW_TAU + GAIT_NU;
static_assert(TSC_QP_N == NX, "generated QP has the wrong number of variables");
static_assert(TSC_QP_M == NC, "generated QP has the wrong number of rows");
constexpr double INF = OSQP_INFTY;

// one flag per generated workspace (the only mutable global state in libgait)
std::atomic<bool> g_in_use[TSC_QP_NWORK];

using MatA = Eigen::Matrix<double, NC, NX>;   // column-major, like CSC
using MatP = Eigen::Matrix<double, NX, NX>;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
}  // namespace

struct gait_tsc {
  const gait_robot *robot;
  int slot;
  OSQPSolver *solver[TSC_NPAT];  // one per contact state (tsc_patterns)
  int pat;                       // contact state of the last solve, -1 before the first
  int eq_row[GAIT_MAX_EQ];
  int motor_dof[GAIT_NU];
  double tau_max[GAIT_NU];
  MatA A;
  MatP P;
  Eigen::Matrix<double, NX, 1> q;
  Eigen::Matrix<double, NC, 1> l, u, ls, us;  // bounds as built, and row-scaled for OSQP
  // the last QP in its state's pattern, as OSQP took it
  double Px[TSC_PAT_MAX_P_NNZ], Ax[TSC_PAT_MAX_A_NNZ], qr[TSC_PAT_MAX_N], lr[TSC_PAT_MAX_M], ur[TSC_PAT_MAX_M];
  // the last solution in the full layout (absent variables and rows 0), for a change of state
  Eigen::Matrix<double, NX, 1> xf;
  Eigen::Matrix<double, NC, 1> yf;
  double xw[TSC_PAT_MAX_N], yw[TSC_PAT_MAX_M];
  double t0[GAIT_NU];
  int have_qp;
};

int gait_tsc_capacity(void) { return TSC_QP_NWORK; }

int gait_tsc_make(const gait_robot *r, gait_tsc **out, char *err, int errlen) {
  if (!r || !out) return GAIT_E_INVAL;
  *out = nullptr;
  int slot = -1;
  for (int k = 0; k < TSC_QP_NWORK && slot < 0; k++) {
    bool expect = false;
    if (g_in_use[k].compare_exchange_strong(expect, true)) slot = k;
  }
  if (slot < 0) {
    if (err && errlen > 0)
      std::snprintf(err, (size_t)errlen, "all %d generated QP workspaces are in use (rebuild with TSC_NWORK=N)", TSC_QP_NWORK);
    return GAIT_E_NOMEM;
  }
  gait_tsc *t = new (std::nothrow) gait_tsc();
  if (!t) { g_in_use[slot] = false; return GAIT_E_NOMEM; }
  t->robot = r;
  t->slot = slot;
  for (int k = 0; k < TSC_NPAT; k++) t->solver[k] = tsc_solvers[slot][k];
  int per_leg[2] = {0, 0};
  const gait_robot_eq *eq = gait_robot_eqs(r);
  for (int i = 0; i < gait_robot_neq(r); i++) {
    int leg = eq[i].leg;
    if (per_leg[leg] >= 2) {
      if (err && errlen > 0) std::snprintf(err, (size_t)errlen, "more than two passive joints in one leg");
      gait_tsc_free(t);
      return GAIT_E_MODEL;
    }
    t->eq_row[i] = ROW_EQ + 2 * leg + per_leg[leg]++;
  }
  for (int i = 0; i < GAIT_NU; i++) {
    t->motor_dof[i] = gait_robot_motor_dof(r, i);
    t->tau_max[i] = gait_robot_tau_max(r, i);
  }
  gait_tsc_cold_start(t);
  *out = t;
  return GAIT_OK;
}

void gait_tsc_free(gait_tsc *t) {
  if (!t) return;
  g_in_use[t->slot] = false;
  delete t;
}

void gait_tsc_cold_start(gait_tsc *t) {
  if (!t) return;
  // the adapted rho lives in the (static, reused) workspaces: back to the setup value, so a reset
  // controller solves exactly like one on never-used workspaces
  for (int k = 0; k < TSC_NPAT; k++) {
    osqp_cold_start(t->solver[k]);
    osqp_update_rho(t->solver[k], TSC_QP_RHO);
  }
  t->pat = -1;
  t->xf.setZero();
  t->yf.setZero();
}

// the generated pattern of a contact state; -1 when no foot is in stance (no pattern: the QP would
// have no forces at all)
static int pattern_of(const int contact[2]) {
  for (int k = 0; k < TSC_NPAT; k++)
    if (tsc_patterns[k].stance[0] == (contact[0] != 0) && tsc_patterns[k].stance[1] == (contact[1] != 0)) return k;
  return -1;
}

int gait_tsc_solve(gait_tsc *t, const gait_robot_terms *tm, const gait_tsc_tasks *ts, gait_tsc_result *res) {
  if (!t || !tm || !ts || !res) return GAIT_E_INVAL;
  const int pk = pattern_of(ts->contact);
  if (pk < 0) return GAIT_E_INVAL;
  const tsc_pattern &pt = tsc_patterns[pk];
  using Eigen::Map;
  const double sf = GAIT_TSC_FSCALE;
  Map<const Eigen::Matrix<double, NV, NV, Eigen::RowMajor>> M(tm->M);
  Map<const Eigen::Matrix<double, NV, 1>> h(tm->h);
  // contact Jacobian of the sole points (24 x 30)
  Eigen::Matrix<double, NF, NV> Jc;
  for (int k = 0; k < GAIT_NPT; k++) Jc.middleRows<3>(3 * k) = Map<const Eigen::Matrix<double, 3, NV, Eigen::RowMajor>>(tm->pt_J[k]);
  // generalised force balance r(x) = M qdd + h - Jc^T f = [M, -sf Jc^T] x + h
  Eigen::Matrix<double, NV, NX> R;
  R.leftCols<NV>() = M;
  R.rightCols<NF>() = -sf * Jc.transpose();

  MatA &A = t->A;
  auto &l = t->l, &u = t->u;
  A.setZero();
  A.middleRows<6>(ROW_DYN) = R.topRows<6>();
  l.segment<6>(ROW_DYN) = -h.head<6>();
  u.segment<6>(ROW_DYN) = -h.head<6>();
  // passive joints (rows of an absent equality stay 0 = 0)
  l.segment<4>(ROW_EQ).setZero();
  u.segment<4>(ROW_EQ).setZero();
  for (int i = 0; i < tm->neq; i++) {
    int row = t->eq_row[i];
    for (int j = 0; j < NV; j++) A(row, j) = tm->eq_G[i][j];
    double b = -tm->eq_drift[i] - ts->eq_kp * tm->eq_r[i] - ts->eq_kd * tm->eq_rd[i];
    l(row) = b;
    u(row) = b;
  }
  for (int s = 0; s < 2; s++) {
    int row = ROW_FOOT + 6 * s;
    A.block<6, NV>(row, 0) = Map<const Eigen::Matrix<double, 6, NV, Eigen::RowMajor>>(tm->foot_J[s]);
    for (int k = 0; k < 6; k++) {
      l(row + k) = ts->contact[s] ? -tm->foot_dJdq[s][k] : -INF;
      u(row + k) = ts->contact[s] ? -tm->foot_dJdq[s][k] : INF;
    }
  }
  for (int k = 0; k < GAIT_NPT; k++) {
    int row = ROW_FRIC + 4 * k, c = NV + 3 * k;
    for (int a = 0; a < 2; a++) {
      A(row + 2 * a, c + a) = 1.0;  A(row + 2 * a, c + 2) = -ts->mu;     // f_a - mu fz <= 0
      A(row + 2 * a + 1, c + a) = 1.0;  A(row + 2 * a + 1, c + 2) = ts->mu; // f_a + mu fz >= 0
      l(row + 2 * a) = -INF;  u(row + 2 * a) = 0.0;
      l(row + 2 * a + 1) = 0.0;  u(row + 2 * a + 1) = INF;
    }
    int s = k / 4;
    for (int a = 0; a < 3; a++) {   // explicit zeros on a swing foot keep ADMM's iterations low
      int row = ROW_FBOX + 3 * k + a;
      A(row, c + a) = 1.0;
      l(row) = !ts->contact[s] ? 0.0 : a < 2 ? -INF : 0.0;
      u(row) = !ts->contact[s] ? 0.0 : a < 2 ? INF : ts->fz_max[s] / sf;
    }
  }
  // motor torque = its joint's row of r, plus the reaction of a passive joint coupled to it
  const gait_robot_eq *eq = gait_robot_eqs(t->robot);
  for (int i = 0; i < GAIT_NU; i++) {
    int dof = t->motor_dof[i], row = ROW_TAU + i;
    A.row(row) = R.row(dof);
    double t0 = h(dof);
    for (int e = 0; e < tm->neq; e++) {
      if (eq[e].dof2 != dof) continue;
      double g = tm->eq_G[e][dof];
      A.row(row) -= g * R.row(eq[e].dof1);
      t0 -= g * h(eq[e].dof1);
    }
    t->t0[i] = t0;
    l(row) = -t->tau_max[i] - t0;
    u(row) = t->tau_max[i] - t0;
  }

  // cost: sum of w |J qdd + drift - a_des|^2 over the tasks
  MatP &P = t->P;
  auto &q = t->q;
  P.setZero();
  q.setZero();
  for (int k = 0; k < 3; k++) {
    P(k, k) += ts->w_base[k];
    q(k) -= ts->w_base[k] * ts->base_acc[k];
    P(3 + k, 3 + k) += ts->w_rot[k];
    q(3 + k) -= ts->w_rot[k] * ts->rot_acc[k];
  }
  for (int s = 0; s < 2; s++) {
    if (ts->contact[s]) continue;
    Map<const Eigen::Matrix<double, 6, NV, Eigen::RowMajor>> J(tm->foot_J[s]);
    Eigen::Matrix<double, 6, 1> w, b;
    for (int k = 0; k < 6; k++) { w(k) = ts->w_foot[s][k]; b(k) = ts->foot_acc[s][k] - tm->foot_dJdq[s][k]; }
    P.topLeftCorner<NV, NV>().noalias() += J.transpose() * w.asDiagonal() * J;
    q.head<NV>().noalias() -= J.transpose() * (w.cwiseProduct(b));
  }
  for (int j = 6; j < NV; j++) {
    P(j, j) += ts->w_q[j];
    q(j) -= ts->w_q[j] * ts->qdd_des[j];
  }
  for (int j = 0; j < NV; j++) P(j, j) += 1e-6;
  for (int k = 0; k < NF; k++) P(NV + k, NV + k) += ts->w_force;

  // rows to unit infinity norm (OSQP's own equilibration is left light: it is redone on every
  // matrix update, and this is the cheap half of it)
  // (the norms run over the pattern's entries only, column by column: A is 0 outside the pattern,
  // which gait_tsc_outside_pattern checks, and a strided scan of every dense row cost more)
  double nrm[NC] = {0}, rs[NC];
  for (int c = 0; c < NX; c++)
    for (int p = tsc_A_p[c]; p < tsc_A_p[c + 1]; p++) {
      const int r = tsc_A_i[p];
      nrm[r] = std::fmax(nrm[r], std::fabs(A(r, c)));
    }
  for (int r = 0; r < NC; r++) {
    rs[r] = nrm[r] > 1e-9 ? 1.0 / nrm[r] : 1.0;
    t->ls(r) = l(r) <= -INF ? -INF : l(r) * rs[r];
    t->us(r) = u(r) >= INF ? INF : u(r) * rs[r];
  }
  // gather the state's columns and rows into its generated pattern (column and row maps ascend, so
  // P's upper triangle stays upper)
  for (int c = 0; c < pt.n; c++) {
    const int fc = pt.col[c];
    t->qr[c] = q(fc);
    for (int p = pt.P_p[c]; p < pt.P_p[c + 1]; p++) t->Px[p] = P(pt.col[pt.P_i[p]], fc);
    for (int p = pt.A_p[c]; p < pt.A_p[c + 1]; p++) {
      const int fr = pt.row[pt.A_i[p]];
      t->Ax[p] = A(fr, fc) * rs[fr];
    }
  }
  for (int r = 0; r < pt.m; r++) {
    t->lr[r] = t->ls(pt.row[r]);
    t->ur[r] = t->us(pt.row[r]);
  }
  t->have_qp = 1;
  OSQPSolver *sv = t->solver[pk];
  OSQPInt rc = osqp_update_data_mat(sv, t->Px, OSQP_NULL, pt.p_nnz, t->Ax, OSQP_NULL, pt.a_nnz);
  if (!rc) rc = osqp_update_data_vec(sv, t->qr, t->lr, t->ur);
  if (!rc && t->pat >= 0 && t->pat != pk) {
    // a change of contact state: start from the last solution (a lifting foot's forces were ramped
    // to 0, a landing foot's start at 0), not from this workspace's iterate of a step ago
    for (int c = 0; c < pt.n; c++) t->xw[c] = t->xf(pt.col[c]);
    for (int r = 0; r < pt.m; r++) t->yw[r] = t->yf(pt.row[r]);
    rc = osqp_warm_start(sv, t->xw, t->yw);
  }
  t->pat = pk;
  if (!rc) rc = osqp_solve(sv);
  res->iter = (int)sv->info->iter;
  res->status = (int)sv->info->status_val;
  res->ok = !rc && (res->status == OSQP_SOLVED || res->status == OSQP_SOLVED_INACCURATE);
  if (!res->ok) {
    osqp_cold_start(sv);  // the iterates of a failed solve are no warm start for the next tick
    t->xf.setZero();
    t->yf.setZero();
    return GAIT_E_QP;
  }
  t->xf.setZero();
  t->yf.setZero();
  for (int c = 0; c < pt.n; c++) t->xf(pt.col[c]) = sv->solution->x[c];
  for (int r = 0; r < pt.m; r++) t->yf(pt.row[r]) = sv->solution->y[r];
  const auto &x = t->xf;
  for (int j = 0; j < NV; j++) res->qdd[j] = x(j);
  for (int k = 0; k < GAIT_NPT; k++)
    for (int a = 0; a < 3; a++) res->f[k][a] = sf * x(NV + 3 * k + a);
  for (int i = 0; i < GAIT_NU; i++) {
    double tau = A.row(ROW_TAU + i).dot(x) + t->t0[i];
    if (!std::isfinite(tau)) { res->ok = 0; return GAIT_E_QP; }
    res->tau[i] = std::fmin(t->tau_max[i], std::fmax(-t->tau_max[i], tau));
  }
  return GAIT_OK;
}

int gait_tsc_last_qp(const gait_tsc *t, gait_tsc_qp *qp) {
  if (!t || !qp) return GAIT_E_INVAL;
  if (!t->have_qp || t->pat < 0) return GAIT_E_STATE;
  const tsc_pattern &pt = tsc_patterns[t->pat];
  qp->pattern = t->pat;
  qp->n = pt.n; qp->m = pt.m; qp->p_nnz = pt.p_nnz; qp->a_nnz = pt.a_nnz;
  qp->P_p = pt.P_p; qp->P_i = pt.P_i; qp->A_p = pt.A_p; qp->A_i = pt.A_i;
  qp->Px = t->Px; qp->q = t->qr; qp->Ax = t->Ax; qp->l = t->lr; qp->u = t->ur;
  return GAIT_OK;
}

int gait_tsc_patterns(void) { return TSC_NPAT; }

int gait_tsc_pattern(int k, gait_tsc_qp *qp) {
  if (k < 0 || k >= TSC_NPAT || !qp) return GAIT_E_INVAL;
  const tsc_pattern &pt = tsc_patterns[k];
  *qp = gait_tsc_qp{};
  qp->pattern = k;
  qp->n = pt.n; qp->m = pt.m; qp->p_nnz = pt.p_nnz; qp->a_nnz = pt.a_nnz;
  qp->P_p = pt.P_p; qp->P_i = pt.P_i; qp->A_p = pt.A_p; qp->A_i = pt.A_i;
  return GAIT_OK;
}

int gait_tsc_solve_qp(gait_tsc *t, int pattern, const double *Px, const double *q, const double *Ax,
                      const double *l, const double *u, int *iter, int *status) {
  if (!t || pattern < 0 || pattern >= TSC_NPAT || !Px || !q || !Ax || !l || !u) return GAIT_E_INVAL;
  const tsc_pattern &pt = tsc_patterns[pattern];
  OSQPSolver *sv = t->solver[pattern];
  OSQPInt rc = osqp_update_data_mat(sv, Px, OSQP_NULL, pt.p_nnz, Ax, OSQP_NULL, pt.a_nnz);
  if (!rc) rc = osqp_update_data_vec(sv, q, l, u);
  if (!rc) rc = osqp_solve(sv);
  if (iter) *iter = (int)sv->info->iter;
  if (status) *status = (int)sv->info->status_val;
  return rc ? GAIT_E_QP : GAIT_OK;
}

double gait_tsc_outside_pattern(const gait_tsc *t) {
  if (!t || !t->have_qp) return 0.0;
  static thread_local bool inA[NC][NX], inP[NX][NX];
  std::memset(inA, 0, sizeof inA);
  std::memset(inP, 0, sizeof inP);
  for (int c = 0; c < NX; c++) {
    for (int p = tsc_A_p[c]; p < tsc_A_p[c + 1]; p++) inA[tsc_A_i[p]][c] = true;
    for (int p = tsc_P_p[c]; p < tsc_P_p[c + 1]; p++) inP[tsc_P_i[p]][c] = true;
  }
  double worst = 0.0;
  for (int c = 0; c < NX; c++) {
    for (int r = 0; r < NC; r++)
      if (!inA[r][c]) worst = std::fmax(worst, std::fabs(t->A(r, c)));
    for (int r = 0; r <= c; r++)
      if (!inP[r][c]) worst = std::fmax(worst, std::fabs(t->P(r, c)));
  }
  return worst;
}
