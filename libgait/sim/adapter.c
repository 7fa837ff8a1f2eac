/* The adapter between a plant MJCF of another structure (closed leg loops, springs: models/
 * digit_closed.xml) and Digit's reduced layout (gait/layout.h), found by name (gait/plant.h). The
 * loops are MuJoCo `connect` equalities; their Jacobian, from mj_jac at both points of each, gives
 * the joints the reduced state leaves out as functions of the ones it has. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <mujoco/mujoco.h>
#include "sim.h"

#define SOLVE_TOL 1e-12  /* m: loop residual at which reset's solve stops */
#define SOLVE_ITERS 50
#define READ_TOL 1e-10   /* m, rad: loop and foot-pose residual at which a read's solve stops */
#define READ_ITERS 10    /* from the measured state, a few steps reach it */

/* The damping gain of each motor's drive (N m s/rad at the joint), as Digit's low-level interface
 * takes one with every torque: the gains that osudrl/roadrunner's Digit stack sends with its policy on
 * the same closed-loop MJCF (hip roll, yaw, pitch, knee 8, 8, 10, 12). The drive damps the motor's
 * measured rate toward the rate the rigid-equivalent state gives it (sim_adapter_read): zero where no
 * spring lies between (the arms), and against a motor swinging on its spring, which the controller's
 * rigid model cannot see and its torques alone would not damp. The toe motors drive cranks through
 * rods with no spring before the foot: no damping. */
static const double DRIVE_KD[GAIT_NJ] = {
  8, 8, 10, 12, 0, 0, 0, 0, 0, 0, 0, 0,
  8, 8, 10, 12, 0, 0, 0, 0, 0, 0, 0, 0,
};

/* the MJCF name of reduced joint j: "l_toe_pitch" -> "left-toe-pitch" */
static void joint_mjcf_name(int j, char *out, size_t n) {
  const char *s = gait_joint_name(j);
  snprintf(out, n, "%s%s", s[0] == 'l' ? "left" : "right", s + 1);
  for (char *c = out; *c; c++) if (*c == '_') *c = '-';
}

/* the MJCF name of motor i: its joint's, but "<side>-toe-A" / "-toe-B" for toe pitch / roll */
static void motor_mjcf_name(int i, char *out, size_t n) {
  const int j = gait_motor_joint(i);
  joint_mjcf_name(j, out, n);
  char *t = strstr(out, "toe-pitch");
  if (t) strcpy(t, "toe-A");
  else if ((t = strstr(out, "toe-roll"))) strcpy(t, "toe-B");
}

static int fail(char *err, int errlen, const char *fmt, const char *what) {
  if (err && errlen > 0) {
    char msg[200];
    snprintf(msg, sizeof msg, fmt, what);
    snprintf(err, (size_t)errlen, "the plant model %s", msg);
  }
  return GAIT_E_MODEL;
}

void sim_adapter_free(sim_adapter *a) {
  free(a->conn); free(a->dep); free(a->dep_of); free(a->key);
  free(a->jacp); free(a->jacr); free(a->C); free(a->r); free(a->A); free(a->AAt);
  free(a->y); free(a->x); free(a->dq);
  free(a->held); free(a->col); free(a->col_of); free(a->E); free(a->EEt); free(a->e); free(a->sol);
  if (a->kin) mj_deleteData(a->kin);
  memset(a, 0, sizeof *a);
}

int sim_adapter_make(gait_plant *p, char *err, int errlen) {
  const mjModel *m = p->m;
  sim_adapter *a = &p->ad;
  p->adapted = !(m->nq == GAIT_NQ && m->nv == GAIT_NV && m->nu == GAIT_NU);
  if (!p->adapted) return GAIT_OK;  /* the reduced layout, as it is */
  char name[64];
  a->base_q = a->base_v = -1;
  const int bj = mj_name2id(m, mjOBJ_JOINT, "base");
  for (int j = 0; j < m->njnt && a->base_q < 0; j++)
    if (m->jnt_type[j] == mjJNT_FREE && (bj < 0 || j == bj)) { a->base_q = m->jnt_qposadr[j]; a->base_v = m->jnt_dofadr[j]; }
  if (a->base_q < 0) return fail(err, errlen, "has no free joint%s", " (base)");
  for (int j = 0; j < GAIT_NJ; j++) {
    joint_mjcf_name(j, name, sizeof name);
    const int id = mj_name2id(m, mjOBJ_JOINT, name);
    if (id < 0 || (m->jnt_type[id] != mjJNT_HINGE && m->jnt_type[id] != mjJNT_SLIDE))
      return fail(err, errlen, "has no hinge joint %s", name);
    a->jq[j] = m->jnt_qposadr[id];
    a->jv[j] = m->jnt_dofadr[id];
  }
  a->dep_of = malloc(sizeof(int) * (size_t)m->nv);
  a->dep = malloc(sizeof(int) * (size_t)m->nv);
  a->conn = malloc(sizeof(int) * (size_t)(m->neq > 0 ? m->neq : 1));
  a->key = malloc(sizeof(double) * (size_t)m->nq);
  if (!a->dep_of || !a->dep || !a->conn || !a->key) return GAIT_E_NOMEM;
  for (int i = 0; i < m->nv; i++) a->dep_of[i] = 1;
  for (int k = 0; k < 6; k++) a->dep_of[a->base_v + k] = -1;
  for (int j = 0; j < GAIT_NJ; j++) a->dep_of[a->jv[j]] = -1;
  a->ndep = 0;
  for (int i = 0; i < m->nv; i++)
    if (a->dep_of[i] > 0) { a->dep_of[i] = a->ndep; a->dep[a->ndep++] = i; }
  a->nlink = 0;
  for (int i = 0; i < GAIT_NU; i++) {
    motor_mjcf_name(i, name, sizeof name);
    const int id = mj_name2id(m, mjOBJ_ACTUATOR, name);
    if (id < 0 || m->actuator_trntype[id] != mjTRN_JOINT) return fail(err, errlen, "has no joint motor %s", name);
    if (!m->actuator_ctrllimited[id]) return fail(err, errlen, "motor %s has no ctrlrange", name);
    a->act[i] = id;
    const int dof = m->jnt_dofadr[m->actuator_trnid[2 * id]];
    if (dof == a->jv[gait_motor_joint(i)]) continue;
    if (a->dep_of[dof] < 0) return fail(err, errlen, "motor %s drives another joint of the reduced layout", name);
    a->link_motor[a->nlink] = i;
    a->link_dof[a->nlink++] = dof;
  }
  a->nconn = 0;
  for (int e = 0; e < m->neq; e++)
    if (m->eq_type[e] == mjEQ_CONNECT && m->eq_active[e]) a->conn[a->nconn++] = e;
  if (a->nlink && !a->nconn) return fail(err, errlen, "has motors on other joints%s but no connect equality", "");
  const int key = mj_name2id(m, mjOBJ_KEY, "stand");
  memcpy(a->key, key >= 0 ? m->key_qpos + (size_t)key * m->nq : m->qpos0, sizeof(double) * (size_t)m->nq);
  const size_t nv = (size_t)m->nv, rows = 3 * (size_t)a->nconn, nd = (size_t)(a->ndep ? a->ndep : 1);
  a->jacp = malloc(sizeof(double) * 6 * nv);
  a->jacr = malloc(sizeof(double) * 3 * nv);
  a->C = malloc(sizeof(double) * (rows ? rows : 1) * nv);
  a->r = malloc(sizeof(double) * (rows ? rows : 1));
  a->A = malloc(sizeof(double) * (rows ? rows : 1) * nd);
  a->AAt = malloc(sizeof(double) * (rows ? rows * rows : 1));
  a->y = malloc(sizeof(double) * (rows ? rows : 1));
  a->x = malloc(sizeof(double) * nd);
  a->dq = malloc(sizeof(double) * nv);
  if (!a->jacp || !a->jacr || !a->C || !a->r || !a->A || !a->AAt || !a->y || !a->x || !a->dq) return GAIT_E_NOMEM;
  /* springs, the foot sites, and the dofs that place the feet and close the loops */
  a->held = calloc(nv, sizeof *a->held);
  a->col = malloc(sizeof(int) * nv);
  a->col_of = malloc(sizeof(int) * nv);
  if (!a->held || !a->col || !a->col_of) return GAIT_E_NOMEM;
  a->nspring = 0;
  for (int j = 0; j < m->njnt; j++)
    if (m->jnt_stiffness[j] > 0 && (m->jnt_type[j] == mjJNT_HINGE || m->jnt_type[j] == mjJNT_SLIDE)) {
      a->held[m->jnt_dofadr[j]] = 1;
      a->nspring++;
    }
  if (!a->nspring) return GAIT_OK;  /* read as measured */
  a->nsite = 0;
  for (int s = 0; s < 2; s++) {
    const char *site = s ? "right-foot" : "left-foot";
    if ((a->site[s] = mj_name2id(m, mjOBJ_SITE, site)) < 0) return fail(err, errlen, "has springs but no site %s", site);
    a->nsite++;
  }
  /* a dof moves a body when its own body is that body or one of its ancestors */
  a->ncol = 0;
  for (int i = 0; i < m->nv; i++) {
    a->col_of[i] = -1;
    if ((i >= a->base_v && i < a->base_v + 6) || a->held[i]) continue;
    int moves = 0;
    for (int k = 0; k < 2 * a->nconn + a->nsite && !moves; k++) {
      int b = k < 2 * a->nconn ? (k % 2 ? m->eq_obj2id[a->conn[k / 2]] : m->eq_obj1id[a->conn[k / 2]])
                               : m->site_bodyid[a->site[k - 2 * a->nconn]];
      for (; b > 0 && !moves; b = m->body_parentid[b]) moves = m->dof_bodyid[i] == b;
    }
    if (moves) { a->col_of[i] = a->ncol; a->col[a->ncol++] = i; }
  }
  const size_t erows = rows + 6 * (size_t)a->nsite, nc = (size_t)(a->ncol ? a->ncol : 1);
  a->E = malloc(sizeof(double) * erows * nc);
  a->EEt = malloc(sizeof(double) * erows * erows);
  a->e = malloc(sizeof(double) * erows);
  a->sol = malloc(sizeof(double) * nc);
  a->kin = mj_makeData(m);
  if (!a->E || !a->EEt || !a->e || !a->sol || !a->kin) return GAIT_E_NOMEM;
  return GAIT_OK;
}

/* The connect residuals (point on body1 minus point on body2) and their Jacobian C (3 nconn x nv) at
 * the data's kinematics (mj_kinematics and mj_comPos done); returns the largest residual. */
static double loop_rows(const mjModel *m, const mjData *d, sim_adapter *a) {
  const int nv = m->nv;
  double worst = 0;
  for (int k = 0; k < a->nconn; k++) {
    const int e = a->conn[k];
    double pt[2][3];
    for (int b = 0; b < 2; b++) {
      const int body = b ? m->eq_obj2id[e] : m->eq_obj1id[e];
      mju_rotVecMat(pt[b], m->eq_data + mjNEQDATA * e + 3 * b, d->xmat + 9 * body);
      mju_addTo3(pt[b], d->xpos + 3 * body);
      mj_jac(m, d, a->jacp + 3 * nv * b, a->jacr, pt[b], body);
    }
    for (int i = 0; i < 3; i++) {
      a->r[3 * k + i] = pt[0][i] - pt[1][i];
      worst = fmax(worst, fabs(a->r[3 * k + i]));
    }
    for (int i = 0; i < 3 * nv; i++) a->C[3 * k * nv + i] = a->jacp[i] - a->jacp[3 * nv + i];
  }
  return worst;
}

/* A = C restricted to the dependent dofs, and the Cholesky factor of A A^T */
static void factor(const mjModel *m, sim_adapter *a) {
  const int rows = 3 * a->nconn;
  for (int i = 0; i < rows; i++)
    for (int u = 0; u < a->ndep; u++) a->A[i * a->ndep + u] = a->C[i * m->nv + a->dep[u]];
  mju_mulMatMatT(a->AAt, a->A, a->A, rows, a->ndep, rows);
  mju_cholFactor(a->AAt, rows, 1e-14);
}

/* x: the minimum-norm dependent-dof vector with A x = rhs (a->y holds rhs, overwritten) */
static void min_norm(sim_adapter *a) {
  const int rows = 3 * a->nconn;
  mju_cholSolve(a->y, a->AAt, a->y, rows);
  mju_mulMatTVec(a->x, a->A, a->y, rows, a->ndep);
}

void sim_adapter_reset(gait_plant *p, const double qpos[GAIT_NQ], const double qvel[GAIT_NV]) {
  const mjModel *m = p->m;
  mjData *d = p->d;
  sim_adapter *a = &p->ad;
  memcpy(d->qpos, a->key, sizeof(double) * (size_t)m->nq);
  memcpy(d->qpos + a->base_q, qpos, 7 * sizeof(double));
  for (int j = 0; j < GAIT_NJ; j++) d->qpos[a->jq[j]] = qpos[GAIT_QPOS_J(j)];
  mju_zero(d->qvel, m->nv);
  if (qvel) {
    memcpy(d->qvel + a->base_v, qvel, 6 * sizeof(double));
    for (int j = 0; j < GAIT_NJ; j++) d->qvel[a->jv[j]] = qvel[GAIT_QVEL_J(j)];
  }
  if (!a->nconn) return;
  const int rows = 3 * a->nconn;
  /* Gauss-Newton on the loop residuals over the dependent joints, minimum-norm steps */
  for (int it = 0;; it++) {
    mj_kinematics(m, d);
    mj_comPos(m, d);
    const double worst = loop_rows(m, d, a);
    factor(m, a);
    if (worst < SOLVE_TOL || it == SOLVE_ITERS) break;
    for (int i = 0; i < rows; i++) a->y[i] = -a->r[i];
    min_norm(a);
    mju_zero(a->dq, m->nv);
    for (int u = 0; u < a->ndep; u++) a->dq[a->dep[u]] = a->x[u];
    mj_integratePos(m, d->qpos, a->dq, 1);
  }
  /* the dependent rates that keep the loops closed: A qd_dep = -C qd_known */
  for (int i = 0; i < rows; i++) {
    double s = 0;
    for (int k = 0; k < m->nv; k++)
      if (a->dep_of[k] < 0) s += a->C[i * m->nv + k] * d->qvel[k];
    a->y[i] = -s;
  }
  min_norm(a);
  for (int u = 0; u < a->ndep; u++) d->qvel[a->dep[u]] = a->x[u];
}

/* The rows of E beyond the loops' (loop_rows done): each foot site's Jacobian over the columns, and in
 * a->e the site's pose error against a->tgt (position, then the world-frame rotation vector). Returns
 * the largest error, loops included. */
static double site_rows(const mjModel *m, const mjData *d, sim_adapter *a, double worst) {
  const int nv = m->nv, nc = a->ncol, r0 = 3 * a->nconn;
  for (int i = 0; i < r0; i++) {
    a->e[i] = a->r[i];
    for (int c = 0; c < nc; c++) a->E[i * nc + c] = a->C[i * nv + a->col[c]];
  }
  for (int s = 0; s < a->nsite; s++) {
    const int site = a->site[s], r = r0 + 6 * s;
    mj_jacSite(m, d, a->jacp, a->jacr, site);
    for (int i = 0; i < 3; i++)
      for (int c = 0; c < nc; c++) {
        a->E[(r + i) * nc + c] = a->jacp[i * nv + a->col[c]];
        a->E[(r + 3 + i) * nc + c] = a->jacr[i * nv + a->col[c]];
      }
    double quat[4], qerr[4], conj[4];
    mju_mat2Quat(quat, d->site_xmat + 9 * site);
    mju_negQuat(conj, a->tgt[s] + 3);
    mju_mulQuat(qerr, quat, conj);
    for (int i = 0; i < 3; i++) a->e[r + i] = d->site_xpos[3 * site + i] - a->tgt[s][i];
    mju_quat2Vel(a->e + r + 3, qerr, 1);
  }
  for (int i = 0; i < r0 + 6 * a->nsite; i++) worst = fmax(worst, fabs(a->e[i]));
  return worst;
}

/* sol = E^T (E E^T)^-1 y: the minimum-norm column vector with E sol = y (y overwritten; EEt factored) */
static void e_min_norm(sim_adapter *a, double *y) {
  const int n = 3 * a->nconn + 6 * a->nsite;
  mju_cholSolve(y, a->EEt, y, n);
  mju_mulMatTVec(a->sol, a->E, y, n, a->ncol);
}

/* The rigid-equivalent legs of the state (q, v) into qpos/qvel (the measured state there already). The
 * reduced layout holds shin and tarsus to the motor joints, so a spring's deflection or swing reported as
 * it is would be motion that model cannot have: a knee motor swinging on its shin spring while the foot
 * stays put reads, on that model, as a whole leg moving. */
static void rigid_equivalent(const gait_plant *p, const double *q, const double *v, double qpos[GAIT_NQ],
                             double qvel[GAIT_NV]) {
  sim_adapter *a = (sim_adapter *)&p->ad;
  const mjModel *m = p->m;
  const int nv = m->nv, nc = a->ncol, n = 3 * a->nconn + 6 * a->nsite;
  mjData *k = a->kin;
  memcpy(k->qpos, q, sizeof(double) * (size_t)m->nq);
  mj_kinematics(m, k);
  mj_comPos(m, k);
  double twist[12];  /* each foot site's measured twist from the joints (the base's motion is common) */
  for (int s = 0; s < a->nsite; s++) {
    const int site = a->site[s];
    memcpy(a->tgt[s], k->site_xpos + 3 * site, 3 * sizeof(double));
    mju_mat2Quat(a->tgt[s] + 3, k->site_xmat + 9 * site);
    mj_jacSite(m, k, a->jacp, a->jacr, site);
    for (int i = 0; i < 3; i++) {
      double lin = 0, ang = 0;
      for (int c = 0; c < nv; c++) {
        if (c >= a->base_v && c < a->base_v + 6) continue;
        lin += a->jacp[i * nv + c] * v[c];
        ang += a->jacr[i * nv + c] * v[c];
      }
      twist[6 * s + i] = lin;
      twist[6 * s + 3 + i] = ang;
    }
  }
  /* Gauss-Newton from the measured configuration with the springs at rest, minimum-norm steps (the
   * rods' spins are the only freedom left) */
  for (int j = 0; j < m->njnt; j++)
    if (a->held[m->jnt_dofadr[j]]) k->qpos[m->jnt_qposadr[j]] = m->qpos_spring[m->jnt_qposadr[j]];
  for (int it = 0;; it++) {
    mj_kinematics(m, k);
    mj_comPos(m, k);
    const double worst = site_rows(m, k, a, loop_rows(m, k, a));
    mju_mulMatMatT(a->EEt, a->E, a->E, n, nc, n);
    mju_cholFactor(a->EEt, n, 1e-14);
    if (worst < READ_TOL || it == READ_ITERS) break;
    for (int i = 0; i < n; i++) a->e[i] = -a->e[i];
    e_min_norm(a, a->e);
    mju_zero(a->dq, nv);
    for (int c = 0; c < nc; c++) a->dq[a->col[c]] = a->sol[c];
    mj_integratePos(m, k->qpos, a->dq, 1);
  }
  /* the rates: loops closed, the feet's twists as measured */
  for (int i = 0; i < n; i++) a->e[i] = i < 3 * a->nconn ? 0 : twist[i - 3 * a->nconn];
  e_min_norm(a, a->e);
  for (int j = 0; j < GAIT_NJ; j++) {
    const int dof = a->jv[j], c = a->col_of[dof];
    if (!a->held[dof] && c < 0) continue;  /* not in a leg: as measured */
    qpos[GAIT_QPOS_J(j)] = k->qpos[a->jq[j]];
    qvel[GAIT_QVEL_J(j)] = a->held[dof] ? 0 : a->sol[c];
  }
}

void sim_adapter_read(const gait_plant *p, const double *q, double qpos[GAIT_NQ], double qvel[GAIT_NV]) {
  /* the adapter's scratch memory (kin, E, C) is written; the plant's state is not */
  const sim_adapter *a = &p->ad;
  const double *v = p->d->qvel;
  memcpy(qpos, q + a->base_q, 7 * sizeof(double));
  memcpy(qvel, v + a->base_v, 6 * sizeof(double));
  for (int j = 0; j < GAIT_NJ; j++) {
    qpos[GAIT_QPOS_J(j)] = q[a->jq[j]];
    qvel[GAIT_QVEL_J(j)] = v[a->jv[j]];
  }
  if (a->kin) rigid_equivalent(p, q, v, qpos, qvel);
}

/* Solves M^T u = b for u (n x n, row-major M; Gaussian elimination with partial pivoting). */
static void solve_transposed(int n, const double *M, const double *b, double *u) {
  double T[GAIT_NU][GAIT_NU + 1];
  for (int i = 0; i < n; i++) {
    for (int k = 0; k < n; k++) T[i][k] = M[k * n + i];
    T[i][n] = b[i];
  }
  for (int c = 0; c < n; c++) {
    int piv = c;
    for (int i = c + 1; i < n; i++) if (fabs(T[i][c]) > fabs(T[piv][c])) piv = i;
    if (piv != c)
      for (int k = 0; k <= n; k++) { double t = T[c][k]; T[c][k] = T[piv][k]; T[piv][k] = t; }
    if (T[c][c] == 0) continue;
    for (int i = c + 1; i < n; i++) {
      const double f = T[i][c] / T[c][c];
      for (int k = c; k <= n; k++) T[i][k] -= f * T[c][k];
    }
  }
  for (int i = n - 1; i >= 0; i--) {
    double s = T[i][n];
    for (int k = i + 1; k < n; k++) s -= T[i][k] * u[k];
    u[i] = T[i][i] != 0 ? s / T[i][i] : 0;
  }
}

static double clamp_ctrl(const mjModel *m, int act, double tau) {
  const double u = tau / m->actuator_gear[6 * act];
  const double lo = m->actuator_ctrlrange[2 * act], hi = m->actuator_ctrlrange[2 * act + 1];
  return u < lo ? lo : (u > hi ? hi : u);
}

/* The reduced layout drives each toe joint directly by one motor, with that motor's damping on it
 * (models/digit.xml); through the rods the cranks' damping D reaches the toe joints as J^T D J, coupled
 * and unequal (at the stand, toe pitch about 1.9 and toe roll about 0.2 times a crank's). The drives'
 * velocity feedback gives back the difference, (J^T D J - D) times the toe joints' rates, so that
 * each toe joint is damped as its direct drive would damp it (J done; k: the linkage motor's index). */
static double link_damping(const mjModel *m, const mjData *d, const sim_adapter *a, int k) {
  const int n = a->nlink;
  double c = 0;
  for (int k2 = 0; k2 < n; k2++) {
    double reflected = 0;
    for (int l = 0; l < n; l++) reflected += a->J[l * n + k] * m->dof_damping[a->link_dof[l]] * a->J[l * n + k2];
    const double direct = k == k2 ? m->dof_damping[a->link_dof[k]] : 0;
    c += (reflected - direct) * d->qvel[a->jv[gait_motor_joint(a->link_motor[k2])]];
  }
  return c;
}

void sim_adapter_torque(gait_plant *p, const double tau[GAIT_NU], double applied[GAIT_NU]) {
  const mjModel *m = p->m;
  mjData *d = p->d;
  sim_adapter *a = &p->ad;
  gait_plant_prepare(p);  /* the kinematics of the current state (mj_step1; the step completes it) */
  double with_drive[GAIT_NU];
  if (a->kin) {
    /* the drives' damping toward the rates of the rigid-equivalent state (sim_adapter_read) */
    double qpos[GAIT_NQ], qvel[GAIT_NV];
    const double *q = p->qpos_pre;  /* staged above: the state before mj_step1 */
    sim_adapter_read(p, q, qpos, qvel);
    for (int i = 0; i < GAIT_NU; i++) {
      const int j = gait_motor_joint(i);
      with_drive[i] = tau[i] + DRIVE_KD[j] * (qvel[GAIT_QVEL_J(j)] - d->qvel[a->jv[j]]);
    }
    tau = with_drive;
  }
  for (int i = 0; i < GAIT_NU; i++) {
    const int act = a->act[i];
    d->ctrl[act] = clamp_ctrl(m, act, tau[i]);
    applied[i] = m->actuator_gear[6 * act] * d->ctrl[act];
  }
  if (!a->nlink) return;
  /* J[l][k] = d(actuated joint l)/d(reduced joint of linkage motor k), the other reduced joints still */
  const int n = a->nlink, rows = 3 * a->nconn;
  loop_rows(m, d, a);
  factor(m, a);
  for (int k = 0; k < n; k++) {
    const int dof = a->jv[gait_motor_joint(a->link_motor[k])];
    for (int i = 0; i < rows; i++) a->y[i] = -a->C[i * m->nv + dof];
    min_norm(a);
    for (int l = 0; l < n; l++) a->J[l * n + k] = a->x[a->dep_of[a->link_dof[l]]];
  }
  /* the joint torques wanted are J^T times the actuated joints' torques */
  double want[GAIT_NU], u[GAIT_NU], got[GAIT_NU];
  for (int k = 0; k < n; k++) want[k] = tau[a->link_motor[k]] + link_damping(m, d, a, k);
  solve_transposed(n, a->J, want, u);
  /* one scale per side for its linkage motors, so that the joint torques they give keep the direction
   * asked: clamping each motor alone would turn a toe torque that one crank cannot give into another
   * one (the loops of one leg do not reach the other's) */
  double scale[2] = {1, 1};
  for (int l = 0; l < n; l++) {
    const int act = a->act[a->link_motor[l]], side = gait_motor_joint(a->link_motor[l]) >= GAIT_J_R_HIP_ROLL;
    const double c = u[l] / m->actuator_gear[6 * act];
    const double lim = c < 0 ? m->actuator_ctrlrange[2 * act] : m->actuator_ctrlrange[2 * act + 1];
    if (fabs(c) > fabs(lim)) scale[side] = fmin(scale[side], lim / c);
  }
  for (int l = 0; l < n; l++) {
    const int act = a->act[a->link_motor[l]], side = gait_motor_joint(a->link_motor[l]) >= GAIT_J_R_HIP_ROLL;
    d->ctrl[act] = clamp_ctrl(m, act, scale[side] * u[l]);
    got[l] = m->actuator_gear[6 * act] * d->ctrl[act];
  }
  for (int k = 0; k < n; k++) {
    double s = 0;
    for (int l = 0; l < n; l++) s += a->J[l * n + k] * got[l];
    applied[a->link_motor[k]] = s;
  }
}
