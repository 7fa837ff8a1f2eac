#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <mujoco/mujoco.h>
#include "gait/mjcf.h"
#include "gait/plant.h"
#include "gait/rng.h"
#include "sim.h"

static int sensors_exact(const gait_world *w) {
  int bias = 0;
  for (int k = 0; k < 3; k++) bias |= w->ori_bias[k] != 0 || w->gyro_bias[k] != 0 || w->vel_bias[k] != 0;
  return !bias && w->enc_noise == 0 && w->enc_bias == 0 && w->enc_offset == 0 && w->enc_vel_noise == 0 &&
         w->ori_noise == 0 && w->gyro_noise == 0 && w->vel_noise == 0;
}

/* The sensors' noise for the current state: drawn for the noisy channels only, in a fixed order. */
static void draw_noise(gait_plant *p) {
  const gait_world *w = &p->w;
  uint64_t *r = &p->rng_sensor;
  if (w->enc_noise > 0) for (int j = 0; j < GAIT_NJ; j++) p->nz_q[j] = w->enc_noise * gait_rng_normal(r);
  if (w->enc_vel_noise > 0) for (int j = 0; j < GAIT_NJ; j++) p->nz_qd[j] = w->enc_vel_noise * gait_rng_normal(r);
  if (w->ori_noise > 0) for (int k = 0; k < 3; k++) p->nz_rot[k] = w->ori_noise * gait_rng_normal(r);
  if (w->gyro_noise > 0) for (int k = 0; k < 3; k++) p->nz_gyro[k] = w->gyro_noise * gait_rng_normal(r);
  if (w->vel_noise > 0) for (int k = 0; k < 3; k++) p->nz_vel[k] = w->vel_noise * gait_rng_normal(r);
}

static void restart_noise(gait_plant *p) {
  p->rng_sensor = p->noise_seed ^ 0x73656e736f72ull;  /* "sensor" */
  p->rng_torque = p->noise_seed ^ 0x746f72717565ull;  /* "torque" */
  draw_noise(p);
}

static int changes_constants(const gait_world *w) {
  return w->mass_scale != 1 || w->mass_rand != 0 || w->com_rand != 0 || w->armature_scale != 1;
}

/* Takes ownership of m. */
static int make(mjModel *m, const gait_world *w, gait_plant **out, char *err, int errlen) {
  gait_plant *p = calloc(1, sizeof *p);
  if (!p) { mj_deleteModel(m); return GAIT_E_NOMEM; }
  p->m = m;
  if (w) p->w = *w; else gait_world_default(&p->w);
  p->made = p->w;
  int rc = gait_world_check(&p->w, err, errlen);
  if (!rc && (p->nlattice = sim_world_lattice_points(&p->w)) > 0 &&
      !(p->lattice = malloc(sizeof(double) * (size_t)p->nlattice))) rc = GAIT_E_NOMEM;
  if (!rc) rc = sim_adapter_make(p, err, errlen);
  if (!rc) rc = sim_world_apply(p, err, errlen);
  if (rc) { gait_plant_free(p); return rc; }
  p->qpos_pre = calloc((size_t)m->nq, sizeof *p->qpos_pre);
  p->ring = p->w.delay_ticks ? calloc((size_t)p->w.delay_ticks * GAIT_NU, sizeof *p->ring) : NULL;
  p->d = mj_makeData(m);
  if (!p->d || !p->qpos_pre || (p->w.delay_ticks && !p->ring)) { gait_plant_free(p); return GAIT_E_NOMEM; }
  if (changes_constants(&p->w))
    mj_setConst(m, p->d);  /* the constants derived from masses and armature (MuJoCo's compiler's) */
  p->exact = sensors_exact(&p->w);
  p->noise_seed = p->w.seed;
  restart_noise(p);
  p->pert_body = -1;
  p->base_body = mj_name2id(m, mjOBJ_BODY, "base");
  if (p->base_body < 0) p->base_body = 1;
  if (p->adapted) {  /* the stand of the reduced layout, through the adapter */
    double q[GAIT_NQ], v[GAIT_NV];
    mj_resetData(m, p->d);
    sim_adapter_read(p, p->ad.key, q, v);
    memset(v, 0, sizeof v);
    rc = gait_plant_reset(p, q, v);
    if (rc) { gait_plant_free(p); return rc; }
  } else {
    int key = mj_name2id(m, mjOBJ_KEY, "stand");
    if (key >= 0) mj_resetDataKeyframe(m, p->d, key);
    mj_forward(m, p->d);
    if (p->ground != GROUND_FLAT) {  /* placed on the ground */
      double q[GAIT_NQ], v[GAIT_NV];
      memcpy(q, p->d->qpos, sizeof q);
      memcpy(v, p->d->qvel, sizeof v);
      if ((rc = gait_plant_reset(p, q, v))) { gait_plant_free(p); return rc; }
    }
  }
  *out = p;
  return GAIT_OK;
}

int gait_plant_make_world(const char *model_path, const gait_world *w, gait_plant **out, char *err, int errlen) {
  if (!out) return GAIT_E_INVAL;
  *out = NULL;
  mjModel *m = NULL;
  int rc = gait_world_load(model_path, w, &m, err, errlen);
  return rc ? rc : make(m, w, out, err, errlen);
}

int gait_plant_make_world_mj(const struct mjModel_ *src, const gait_world *w, gait_plant **out, char *err,
                             int errlen) {
  if (!out) return GAIT_E_INVAL;
  *out = NULL;
  if (!src) return GAIT_E_INVAL;
  mjModel *m = mj_copyModel(NULL, src);
  return m ? make(m, w, out, err, errlen) : GAIT_E_NOMEM;
}

int gait_plant_make(const char *model_path, gait_plant **out, char *err, int errlen) {
  return gait_plant_make_world(model_path, NULL, out, err, errlen);
}

int gait_plant_make_mj(const struct mjModel_ *src, gait_plant **out) {
  return gait_plant_make_world_mj(src, NULL, out, NULL, 0);
}

void gait_plant_free(gait_plant *p) {
  if (!p) return;
  if (p->d) mj_deleteData(p->d);
  if (p->m) mj_deleteModel(p->m);
  sim_adapter_free(&p->ad);
  free(p->qpos_pre);
  free(p->ring);
  free(p->lattice);
  free(p);
}

/* what sim_world_apply changes in the model */
static int changes_model(const gait_world *w) {
  return changes_constants(w) || w->friction != 0 || w->damping_scale != 1 || w->torque_scale != 1 ||
         sim_world_ground_kind(w) != GROUND_FLAT;
}

static int fit_error(char *err, int errlen, const char *what) {
  if (err && errlen > 0) snprintf(err, (size_t)errlen, "world: %s", what);
  return GAIT_E_INVAL;
}

/* The model restored from src and the world applied on it. */
static int apply_on(gait_plant *p, const mjModel *src, const gait_world *w, char *err, int errlen) {
  mj_copyModel(p->m, src);
  p->w = *w;
  memset(p->enc_off, 0, sizeof p->enc_off);
  int rc = sim_world_apply(p, err, errlen);
  if (!rc && changes_constants(w)) mj_setConst(p->m, p->d);
  return rc;
}

int gait_plant_set_world(gait_plant *p, const struct mjModel_ *src, const gait_world *w, char *err, int errlen) {
  if (!p || !src || !w) return GAIT_E_INVAL;
  int rc = gait_world_check(w, err, errlen);
  if (rc) return rc;
  const mjModel *m = p->m;
  if (src->nbuffer != m->nbuffer || src->nbody != m->nbody || src->ngeom != m->ngeom || src->nq != m->nq ||
      src->nhfield != m->nhfield || src->npair != m->npair) {
    if (err && errlen > 0) snprintf(err, (size_t)errlen, "gait_plant_set_world: not the model the plant was made from");
    return GAIT_E_MODEL;
  }
  const gait_world *b = &p->made;
  const int hf = sim_world_ground_kind(w) == GROUND_HFIELD, made_hf = sim_world_ground_kind(b) == GROUND_HFIELD;
  if (w->delay_ticks > b->delay_ticks) return fit_error(err, errlen, "delay_ticks is more than the plant was made for");
  if (hf && !made_hf) return fit_error(err, errlen, "stairs or rough ground on a plant made without a heightfield");
  if (made_hf && (w->ground_extent != b->ground_extent || w->ground_cell != b->ground_cell))
    return fit_error(err, errlen, "ground_extent and ground_cell differ from the plant's heightfield");
  gait_state s;
  gait_plant_true_state(p, &s);
  const gait_world old = p->w;
  if ((rc = apply_on(p, src, w, err, errlen))) {
    apply_on(p, src, &old, NULL, 0);  /* applied before, on the same model */
    gait_plant_reset(p, s.qpos, s.qvel);
    return rc;
  }
  p->exact = sensors_exact(&p->w);
  memset(p->nz_q, 0, sizeof p->nz_q);
  memset(p->nz_qd, 0, sizeof p->nz_qd);
  memset(p->nz_rot, 0, sizeof p->nz_rot);
  memset(p->nz_gyro, 0, sizeof p->nz_gyro);
  memset(p->nz_vel, 0, sizeof p->nz_vel);
  p->noise_seed = p->w.seed;
  p->changed_model = changes_model(&p->w);
  if (!p->reworlded) { p->matched_model = 0; p->reworlded = 1; }  /* the last comparison saw the made world */
  return gait_plant_reset(p, s.qpos, s.qvel);
}

const gait_world *gait_plant_world(const gait_plant *p) { return p ? &p->w : NULL; }
int gait_plant_adapted(const gait_plant *p) { return p ? p->adapted : 0; }

int gait_plant_reseed(gait_plant *p, uint64_t seed) {
  if (!p) return GAIT_E_INVAL;
  p->noise_seed = seed;
  restart_noise(p);
  return GAIT_OK;
}

double gait_plant_ground_height(const gait_plant *p, double x, double y) {
  return p ? sim_ground_height(p, x, y) : 0.0;
}

/* On ground that is not flat: the height that lifts the lowest sole sphere onto the ground. */
static double ground_lift(gait_plant *p) {
  mj_kinematics(p->m, p->d);
  double lift = -INFINITY;
  for (int k = 0; k < p->nsole; k++) {
    const int g = p->sole[k];
    const double *c = p->d->geom_xpos + 3 * g;
    lift = fmax(lift, sim_ground_height(p, c[0], c[1]) - (c[2] - p->m->geom_size[3 * g]));
  }
  return isfinite(lift) ? lift : 0.0;
}

int gait_plant_reset(gait_plant *p, const double qpos[GAIT_NQ], const double qvel[GAIT_NV]) {
  if (!p || !qpos) return GAIT_E_INVAL;
  for (int i = 0; i < GAIT_NQ; i++) if (!isfinite(qpos[i])) return GAIT_E_NONFINITE;
  if (qvel) for (int i = 0; i < GAIT_NV; i++) if (!isfinite(qvel[i])) return GAIT_E_NONFINITE;
  mj_resetData(p->m, p->d);
  p->pert_body = -1;
  if (p->adapted) sim_adapter_reset(p, qpos, qvel);
  else {
    memcpy(p->d->qpos, qpos, sizeof(double) * GAIT_NQ);
    if (qvel) memcpy(p->d->qvel, qvel, sizeof(double) * GAIT_NV);
  }
  if (p->ground != GROUND_FLAT) p->d->qpos[p->adapted ? p->ad.base_q + 2 : 2] += ground_lift(p);
  mj_forward(p->m, p->d);
  p->staged = 0;
  if (p->ring) memset(p->ring, 0, sizeof(double) * (size_t)p->w.delay_ticks * GAIT_NU);
  p->ring_head = 0;
  memset(p->applied, 0, sizeof p->applied);
  restart_noise(p);
  return GAIT_OK;
}

int gait_plant_prepare(gait_plant *p) {
  if (!p) return GAIT_E_INVAL;
  if (!p->staged) {
    memcpy(p->qpos_pre, p->d->qpos, sizeof(double) * (size_t)p->m->nq);
    mj_step1(p->m, p->d);
  }
  p->staged = 1;
  return GAIT_OK;
}

int gait_plant_true_state(const gait_plant *p, gait_state *s) {
  if (!p || !s) return GAIT_E_INVAL;
  memset(s, 0, sizeof *s);
  s->utime = (int64_t)llround(p->d->time * 1e6);
  const double *q = p->staged ? p->qpos_pre : p->d->qpos;
  if (p->adapted) sim_adapter_read(p, q, s->qpos, s->qvel);
  else {
    memcpy(s->qpos, q, sizeof s->qpos);
    memcpy(s->qvel, p->d->qvel, sizeof s->qvel);
  }
  return GAIT_OK;
}

int gait_plant_state(const gait_plant *p, gait_state *s) {
  int rc = gait_plant_true_state(p, s);
  if (rc || p->exact) return rc;
  const gait_world *w = &p->w;
  for (int j = 0; j < GAIT_NJ; j++) {
    s->qpos[GAIT_QPOS_J(j)] += w->enc_bias + p->enc_off[j] + p->nz_q[j];
    s->qvel[GAIT_QVEL_J(j)] += p->nz_qd[j];
  }
  double rot[3];  /* the orientation turned by bias + noise, a rotation vector in the base frame */
  for (int k = 0; k < 3; k++) rot[k] = w->ori_bias[k] + p->nz_rot[k];
  mju_quatIntegrate(s->qpos + 3, rot, 1.0);
  for (int k = 0; k < 3; k++) {
    s->qvel[k] += w->vel_bias[k] + p->nz_vel[k];
    s->qvel[3 + k] += w->gyro_bias[k] + p->nz_gyro[k];
  }
  return GAIT_OK;
}

/* The torque leaving the delay line, with its noise, onto the actuators. */
static void apply_torque(gait_plant *p, const double *tau) {
  double t[GAIT_NU];
  memcpy(t, tau, sizeof t);
  if (p->w.torque_noise > 0)
    for (int i = 0; i < GAIT_NU; i++) t[i] += p->w.torque_noise * gait_rng_normal(&p->rng_torque);
  if (p->adapted) { sim_adapter_torque(p, t, p->applied); return; }
  for (int i = 0; i < GAIT_NU; i++) {
    /* ctrl is motor-side; ctrlrange limits it (ctrllimited in the model) */
    double gear = p->m->actuator_gear[6 * i];
    double u = t[i] / gear;
    double lo = p->m->actuator_ctrlrange[2 * i], hi = p->m->actuator_ctrlrange[2 * i + 1];
    p->d->ctrl[i] = u < lo ? lo : (u > hi ? hi : u);
    p->applied[i] = gear * p->d->ctrl[i];
  }
}

int gait_plant_set_torque(gait_plant *p, const double tau[GAIT_NU]) {
  if (!p || !tau) return GAIT_E_INVAL;
  for (int i = 0; i < GAIT_NU; i++) if (!isfinite(tau[i])) return GAIT_E_NONFINITE;
  if (!p->w.delay_ticks) { apply_torque(p, tau); return GAIT_OK; }
  double *slot = p->ring + (size_t)p->ring_head * GAIT_NU, out[GAIT_NU];
  memcpy(out, slot, sizeof out);
  memcpy(slot, tau, sizeof out);
  p->ring_head = (p->ring_head + 1) % p->w.delay_ticks;
  apply_torque(p, out);
  return GAIT_OK;
}

int gait_plant_applied_torque(const gait_plant *p, double tau[GAIT_NU]) {
  if (!p || !tau) return GAIT_E_INVAL;
  memcpy(tau, p->applied, sizeof p->applied);
  return GAIT_OK;
}

int gait_plant_set_push(gait_plant *p, double fx, double fy, double fz) {
  if (!p) return GAIT_E_INVAL;
  if (!isfinite(fx) || !isfinite(fy) || !isfinite(fz)) return GAIT_E_NONFINITE;
  double *f = p->d->xfrc_applied + 6 * p->base_body;
  const double *w = p->pert_body == p->base_body ? p->pert : NULL;
  f[0] = fx + (w ? w[0] : 0); f[1] = fy + (w ? w[1] : 0); f[2] = fz + (w ? w[2] : 0);
  return GAIT_OK;
}

int gait_plant_set_perturb(gait_plant *p, int body, const double wrench[6]) {
  if (!p || body >= p->m->nbody) return GAIT_E_INVAL;
  if (wrench) for (int i = 0; i < 6; i++) if (!isfinite(wrench[i])) return GAIT_E_NONFINITE;
  /* xfrc_applied also holds the push: take the old perturbation out, put the new one in */
  if (p->pert_body > 0)
    for (int i = 0; i < 6; i++) p->d->xfrc_applied[6 * p->pert_body + i] -= p->pert[i];
  p->pert_body = -1;
  if (body <= 0 || !wrench) return GAIT_OK;
  p->pert_body = body;
  for (int i = 0; i < 6; i++) {
    p->pert[i] = wrench[i];
    p->d->xfrc_applied[6 * body + i] += wrench[i];
  }
  return GAIT_OK;
}

int gait_plant_step(gait_plant *p, double dt) {
  if (!p || !(dt > 0)) return GAIT_E_INVAL;
  int n = (int)lround(dt / p->m->opt.timestep);
  if (n < 1) n = 1;
  for (int i = 0; i < n; i++) {
    if (i == 0 && p->staged) mj_step2(p->m, p->d);  /* mj_step1 + mj_step2 = mj_step (Euler) */
    else mj_step(p->m, p->d);
  }
  p->staged = 0;
  for (int i = 0; i < p->m->nq; i++) if (!isfinite(p->d->qpos[i])) return GAIT_E_NONFINITE;
  for (int i = 0; i < p->m->nv; i++) if (!isfinite(p->d->qvel[i])) return GAIT_E_NONFINITE;
  if (!p->exact) draw_noise(p);
  return GAIT_OK;
}

double gait_plant_time(const gait_plant *p) { return p ? p->d->time : 0.0; }
double gait_plant_timestep(const gait_plant *p) { return p ? p->m->opt.timestep : 0.0; }
const struct mjModel_ *gait_plant_mjmodel(const gait_plant *p) { return p ? p->m : NULL; }
const struct mjData_ *gait_plant_mjdata(const gait_plant *p) { return p ? p->d : NULL; }

gait_fall gait_plant_fallen(const gait_plant *p) {
  if (!p) return GAIT_FELL_LOW;
  gait_state s;
  gait_plant_true_state(p, &s);
  return gait_fall_test(s.qpos, sim_ground_height(p, s.qpos[0], s.qpos[1]));
}

int gait_tick_plant(const gait_model *m, gait_data *d, gait_plant *p, const gait_command *cmd,
                    gait_output *out) {
  if (!m || !d || !p || !cmd || !out) return GAIT_E_INVAL;
  gait_state s;
  gait_plant_state(p, &s);
  if (!p->staged || !p->exact || p->adapted || p->changed_model) return gait_tick(m, d, &s, cmd, out);
  if (gait_model_serial(m) != p->matched_model) {  /* once per controller model: the whole model */
    p->matched_model = gait_model_serial(m);
    p->matched = gait_model_matches(m, p->m);
  }
  return p->matched ? gait_tick_staged(m, d, &s, cmd, out, p->d) : gait_tick(m, d, &s, cmd, out);
}
