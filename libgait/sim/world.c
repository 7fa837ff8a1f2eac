/* The world a plant simulates (gait_world): its configuration, the plant MJCF's parse with the world's
 * ground, the perturbations of the robot's model, and the ground's height. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <mujoco/mujoco.h>
#include "gait/mjcf.h"
#include "gait/rng.h"
#include "sim.h"

#define GROUND_POINTS_MAX (4 * 1024 * 1024)
#define GROUND_BASE 1.0  /* m: the heightfield's depth below its lowest point */

void gait_world_default(gait_world *w) {
  if (!w) return;
  memset(w, 0, sizeof *w);
  w->mass_scale = 1;
  w->damping_scale = 1;
  w->armature_scale = 1;
  w->torque_scale = 1;
  w->rough_wavelength = 1;
  w->ground_extent = 10;
  w->ground_cell = 0.02;
}

int gait_world_is_default(const gait_world *w) {
  if (!w) return 1;
  int bias = 0;
  for (int k = 0; k < 3; k++) bias |= w->ori_bias[k] != 0 || w->gyro_bias[k] != 0 || w->vel_bias[k] != 0;
  /* the seed alone draws nothing; the ground's extent and cell matter only with stairs or rough ground */
  return !bias && w->mass_scale == 1 && w->mass_rand == 0 && w->com_rand == 0 && w->friction == 0 &&
         w->damping_scale == 1 && w->armature_scale == 1 && w->torque_scale == 1 && w->delay_ticks == 0 &&
         w->torque_noise == 0 && w->enc_noise == 0 && w->enc_bias == 0 && w->enc_offset == 0 &&
         w->enc_vel_noise == 0 && w->ori_noise == 0 && w->gyro_noise == 0 && w->vel_noise == 0 &&
         sim_world_ground_kind(w) == GROUND_FLAT;
}

/* name is in range [lo, hi] (finite) */
static int bad_range(const char *name, double v, double lo, double hi, char *err, int errlen) {
  if (isfinite(v) && v >= lo && v <= hi) return 0;
  if (err && errlen > 0) snprintf(err, (size_t)errlen, "world: %s = %g is outside %g..%g", name, v, lo, hi);
  return 1;
}

int gait_world_check(const gait_world *w, char *err, int errlen) {
  if (!w) return GAIT_OK;
  struct { const char *name; double v, lo, hi; } r[] = {
    {"mass_scale", w->mass_scale, 0.2, 5}, {"mass_rand", w->mass_rand, 0, 0.9}, {"com_rand", w->com_rand, 0, 0.2},
    {"damping_scale", w->damping_scale, 0, 100}, {"armature_scale", w->armature_scale, 0, 100},
    {"torque_scale", w->torque_scale, 0.01, 10}, {"delay_ticks", w->delay_ticks, 0, GAIT_WORLD_DELAY_MAX},
    {"torque_noise", w->torque_noise, 0, 1000}, {"enc_noise", w->enc_noise, 0, 0.5},
    {"enc_bias", w->enc_bias, -0.5, 0.5}, {"enc_offset", w->enc_offset, 0, 0.5},
    {"enc_vel_noise", w->enc_vel_noise, 0, 50}, {"ori_noise", w->ori_noise, 0, 0.5},
    {"ori_bias[0]", w->ori_bias[0], -0.5, 0.5}, {"ori_bias[1]", w->ori_bias[1], -0.5, 0.5},
    {"ori_bias[2]", w->ori_bias[2], -0.5, 0.5}, {"gyro_noise", w->gyro_noise, 0, 10},
    {"gyro_bias[0]", w->gyro_bias[0], -10, 10}, {"gyro_bias[1]", w->gyro_bias[1], -10, 10},
    {"gyro_bias[2]", w->gyro_bias[2], -10, 10}, {"vel_noise", w->vel_noise, 0, 10},
    {"vel_bias[0]", w->vel_bias[0], -10, 10}, {"vel_bias[1]", w->vel_bias[1], -10, 10},
    {"vel_bias[2]", w->vel_bias[2], -10, 10}, {"slope_pitch", w->slope_pitch, -0.5, 0.5},
    {"slope_roll", w->slope_roll, -0.5, 0.5}, {"step_height", w->step_height, -0.5, 0.5},
    {"rough_amplitude", w->rough_amplitude, 0, 0.5}, {"ground_extent", w->ground_extent, 1, 100},
    {"ground_cell", w->ground_cell, 0.005, 1},
  };
  for (size_t i = 0; i < sizeof r / sizeof r[0]; i++)
    if (bad_range(r[i].name, r[i].v, r[i].lo, r[i].hi, err, errlen)) return GAIT_E_INVAL;
  if (w->friction != 0 && bad_range("friction", w->friction, 0.01, 5, err, errlen)) return GAIT_E_INVAL;
  if (w->step_height != 0 && bad_range("step_distance", w->step_distance, 0.1, w->ground_extent, err, errlen))
    return GAIT_E_INVAL;
  if (w->rough_amplitude != 0 && bad_range("rough_wavelength", w->rough_wavelength, 0.1, 20, err, errlen))
    return GAIT_E_INVAL;
  if (sim_world_ground_kind(w) == GROUND_HFIELD) {
    const double n = floor(2 * w->ground_extent / w->ground_cell + 0.5) + 1;
    if (n * n > GROUND_POINTS_MAX) {
      if (err && errlen > 0)
        snprintf(err, (size_t)errlen, "world: ground_extent %g at ground_cell %g is %.0f points, more than %d",
                 w->ground_extent, w->ground_cell, n * n, GROUND_POINTS_MAX);
      return GAIT_E_INVAL;
    }
  }
  return GAIT_OK;
}

int sim_world_ground_kind(const gait_world *w) {
  if (!w) return GROUND_FLAT;
  if (w->step_height != 0 || w->rough_amplitude != 0) return GROUND_HFIELD;
  return w->slope_pitch != 0 || w->slope_roll != 0 ? GROUND_PLANE : GROUND_FLAT;
}

/* --- the ground as a function ---------------------------------------------------------------------- */

static double smooth(double f) { return f * f * (3 - 2 * f); }

typedef struct {
  const gait_world *w;
  double tan_p, tan_r;  /* the slope's */
  int nl;           /* lattice points per axis */
  double *lattice;  /* nl x nl rough-ground heights */
} terrain;

int sim_world_lattice_points(const gait_world *w) {
  if (w->rough_amplitude == 0) return 0;
  const int nl = (int)ceil(2 * w->ground_extent / w->rough_wavelength) + 2;
  return nl * nl;
}

/* buf (NULL: malloc'd here, freed by the caller) holds at least sim_world_lattice_points(w) values */
static int terrain_make(const gait_world *w, terrain *t, double *buf) {
  t->w = w;
  t->tan_p = tan(w->slope_pitch);
  t->tan_r = tan(w->slope_roll);
  t->nl = 0;
  t->lattice = NULL;
  if (w->rough_amplitude == 0) return GAIT_OK;
  t->nl = (int)ceil(2 * w->ground_extent / w->rough_wavelength) + 2;
  t->lattice = buf ? buf : malloc(sizeof(double) * (size_t)t->nl * (size_t)t->nl);
  if (!t->lattice) return GAIT_E_NOMEM;
  uint64_t rng = w->seed ^ 0x67726f756e64ull;  /* "ground" */
  for (int i = 0; i < t->nl * t->nl; i++) t->lattice[i] = w->rough_amplitude * (2 * gait_rng_uniform(&rng) - 1);
  return GAIT_OK;
}

/* the ground's height as the world defines it (the heightfield samples it) */
static double terrain_height(const terrain *t, double x, double y) {
  const gait_world *w = t->w;
  double z = x * t->tan_p + y * t->tan_r;
  if (w->step_height != 0 && x >= w->step_distance) z += w->step_height * floor(x / w->step_distance);
  if (t->lattice && x * x + y * y > 0.24) {  /* (a sure bound on r <= 0.5, without the root) */
    const double r2 = x * x + y * y, r = r2 > 1.01 ? 1 : hypot(x, y);
    if (r > 0.5) {
      double u = (x + w->ground_extent) / w->rough_wavelength, v = (y + w->ground_extent) / w->rough_wavelength;
      int i = (int)floor(u), j = (int)floor(v);
      i = i < 0 ? 0 : (i > t->nl - 2 ? t->nl - 2 : i);
      j = j < 0 ? 0 : (j > t->nl - 2 ? t->nl - 2 : j);
      const double fu = smooth(fmin(fmax(u - i, 0), 1)), fv = smooth(fmin(fmax(v - j, 0), 1));
      const double *L = t->lattice;
      const int n = t->nl;
      const double h = (1 - fv) * ((1 - fu) * L[j * n + i] + fu * L[j * n + i + 1]) +
                       fv * ((1 - fu) * L[(j + 1) * n + i] + fu * L[(j + 1) * n + i + 1]);
      z += (r >= 1 ? 1 : smooth((r - 0.5) / 0.5)) * h;
    }
  }
  return z;
}

/* the heightfield's grid and elevation range (bounds of the terrain over the grid, seed-independent) */
typedef struct { int n; double extent, zmin, zmax; } hfield_shape;

static hfield_shape shape_of(const gait_world *w) {
  hfield_shape s;
  s.n = (int)floor(2 * w->ground_extent / w->ground_cell + 0.5) + 1;
  s.extent = w->ground_extent;
  const double slope = s.extent * (fabs(tan(w->slope_pitch)) + fabs(tan(w->slope_roll)));
  double stairs = 0;
  if (w->step_height != 0) stairs = w->step_height * floor(s.extent / w->step_distance);
  s.zmin = -slope + fmin(0, stairs) - w->rough_amplitude;
  s.zmax = slope + fmax(0, stairs) + w->rough_amplitude;
  return s;
}

/* fills the heightfield with w's ground (data in [0, 1] of the model's elevation range, from zmin, the
 * geom's height; row r at y, column c at x); buf: as terrain_make's */
static int fill_hfield(mjModel *m, int hf, double zmin, const gait_world *w, double *buf) {
  terrain t;
  int rc = terrain_make(w, &t, buf);
  if (rc) return rc;
  const int n = m->hfield_ncol[hf];
  float *data = m->hfield_data + m->hfield_adr[hf];
  const double extent = m->hfield_size[4 * hf], range = m->hfield_size[4 * hf + 2];
  const double cell = 2 * extent / (n - 1);
  for (int r = 0; r < m->hfield_nrow[hf]; r++)
    for (int c = 0; c < n; c++) {
      const double z = terrain_height(&t, -extent + c * cell, -extent + r * cell);
      const double u = (z - zmin) / range;
      data[r * n + c] = (float)(u < 0 ? 0 : (u > 1 ? 1 : u));
    }
  if (!buf) free(t.lattice);
  return GAIT_OK;
}

double sim_ground_height(const gait_plant *p, double x, double y) {
  if (p->ground == GROUND_FLAT) return 0.0;
  if (p->ground == GROUND_PLANE) return x * p->tan_p + y * p->tan_r;
  /* bilinear in the heightfield's grid, as MuJoCo sees it (geom pos + size[2] x data) */
  const mjModel *m = p->m;
  const int hf = p->hfield, nr = m->hfield_nrow[hf], nc = m->hfield_ncol[hf];
  const double *sz = m->hfield_size + 4 * hf, *pos = m->geom_pos + 3 * p->floor_geom;
  const float *data = m->hfield_data + m->hfield_adr[hf];
  const double u = (x - pos[0] + sz[0]) / (2 * sz[0]) * (nc - 1), v = (y - pos[1] + sz[1]) / (2 * sz[1]) * (nr - 1);
  if (!(u >= 0 && u <= nc - 1 && v >= 0 && v <= nr - 1)) return -INFINITY;  /* off the ground */
  int c = (int)u, r = (int)v;
  if (c > nc - 2) c = nc - 2;
  if (r > nr - 2) r = nr - 2;
  const double fu = u - c, fv = v - r;
  const double h = (1 - fv) * ((1 - fu) * data[r * nc + c] + fu * data[r * nc + c + 1]) +
                   fv * ((1 - fu) * data[(r + 1) * nc + c] + fu * data[(r + 1) * nc + c + 1]);
  return pos[2] + sz[2] * h;
}

/* --- the parse ----------------------------------------------------------------------------------- */


/* the first occurrence of pat outside XML comments; NULL if none */
static const char *find_outside_comments(const char *text, const char *pat) {
  const char *p = text;
  for (;;) {
    const char *hit = strstr(p, pat), *c = strstr(p, "<!--");
    if (!hit || !c || hit < c) return hit;
    const char *e = strstr(c + 4, "-->");
    if (!e) return NULL;
    p = e + 3;
  }
}

/* The MJCF text with its `floor` geom replaced by a heightfield geom of the same name and the
 * heightfield asset added. Returns malloc'd text, or NULL with a reason. */
static char *with_hfield(const char *text, const gait_world *w, char *err, int errlen) {
  const char *name = find_outside_comments(text, "name=\"floor\"");
  const char *g = NULL;
  for (const char *q = name; q && q > text; q--)
    if (!strncmp(q, "<geom", 5)) { g = q; break; }
  const char *gend = g ? strstr(g, "/>") : NULL;
  const char *mj = find_outside_comments(text, "<mujoco");
  if (!name || !g || !gend || !mj || gend < name || memchr(g, '>', (size_t)(gend - g))) {
    if (err && errlen > 0) snprintf(err, (size_t)errlen, "the plant model has no <geom name=\"floor\" .../> to replace by the ground");
    return NULL;
  }
  /* the floor's attributes, less those of its shape and pose */
  char attrs[2048] = "";
  size_t al = 0;
  for (const char *a = g + 5; a < gend;) {
    while (a < gend && (*a == ' ' || *a == '\n' || *a == '\r' || *a == '\t')) a++;
    const char *eq = memchr(a, '=', (size_t)(gend - a));
    if (!eq || eq[1] != '"') break;
    const char *close = memchr(eq + 2, '"', (size_t)(gend - eq - 2));
    if (!close) break;
    const size_t klen = (size_t)(eq - a);
    static const char *const drop[] = {"type", "size", "pos", "quat", "euler", "axisangle", "xyaxes", "zaxis", "hfield"};
    int keep = 1;
    for (size_t i = 0; i < sizeof drop / sizeof drop[0]; i++)
      if (klen == strlen(drop[i]) && !strncmp(a, drop[i], klen)) keep = 0;
    const size_t len = (size_t)(close + 1 - a);
    if (keep && al + len + 2 < sizeof attrs) { attrs[al++] = ' '; memcpy(attrs + al, a, len); al += len; attrs[al] = 0; }
    a = close + 1;
  }
  const hfield_shape sh = shape_of(w);
  char geom[2600], asset[400];
  snprintf(geom, sizeof geom, "<geom%s type=\"hfield\" hfield=\"%s\" pos=\"0 0 %.17g\"", attrs, SIM_GROUND_NAME, sh.zmin);
  snprintf(asset, sizeof asset, "\n    <hfield name=\"%s\" nrow=\"%d\" ncol=\"%d\" size=\"%.17g %.17g %.17g %g\"/>\n", SIM_GROUND_NAME,
           sh.n, sh.n, sh.extent, sh.extent, sh.zmax - sh.zmin, GROUND_BASE);
  const char *as = find_outside_comments(text, "<asset>");
  const char *ins;  /* where the asset goes */
  int wrap = 0;
  if (as) ins = as + strlen("<asset>");
  else { ins = strchr(mj, '>'); if (!ins) return NULL; ins++; wrap = 1; }
  const size_t n = strlen(text) + strlen(geom) + strlen(asset) + 32;
  char *out = malloc(n);
  if (!out) return NULL;
  /* text up to ins, the asset, text up to the geom, the new geom, the rest */
  size_t o = 0;
#define PUT(ptr, len) do { memcpy(out + o, (ptr), (len)); o += (len); } while (0)
  if (ins < g) {
    PUT(text, (size_t)(ins - text));
    if (wrap) PUT("<asset>", 7);
    PUT(asset, strlen(asset));
    if (wrap) PUT("</asset>", 8);
    PUT(ins, (size_t)(g - ins));
    PUT(geom, strlen(geom));
    PUT(gend, strlen(gend));
  } else {  /* the asset section after the floor */
    PUT(text, (size_t)(g - text));
    PUT(geom, strlen(geom));
    PUT(gend, (size_t)(ins - gend));
    if (wrap) PUT("<asset>", 7);
    PUT(asset, strlen(asset));
    if (wrap) PUT("</asset>", 8);
    PUT(ins, strlen(ins));
  }
#undef PUT
  out[o] = 0;
  return out;
}

static char *read_text(const char *path) {
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  char *buf = NULL;
  if (!fseek(f, 0, SEEK_END)) {
    long n = ftell(f);
    if (n >= 0 && !fseek(f, 0, SEEK_SET) && (buf = malloc((size_t)n + 1))) {
      if (fread(buf, 1, (size_t)n, f) != (size_t)n) { free(buf); buf = NULL; }
      else buf[n] = 0;
    }
  }
  fclose(f);
  return buf;
}

/* the file name part of a path, as MuJoCo's virtual file system names its files */
static const char *base_name(const char *path) {
  const char *s = strrchr(path, '/');
  return s ? s + 1 : path;
}

int gait_world_load(const char *path, const gait_world *w, struct mjModel_ **out, char *err, int errlen) {
  if (!out) return GAIT_E_INVAL;
  *out = NULL;
  int rc = gait_world_check(w, err, errlen);
  if (rc) return rc;
  if (!path) path = gait_default_model_path();
  mjModel *m = NULL;
  if (sim_world_ground_kind(w) != GROUND_HFIELD) {
    if ((rc = gait_mjcf_parse(path, NULL, &m, err, errlen))) return rc;
  } else {
    char *text = read_text(path);
    if (!text) {
      if (err && errlen > 0) snprintf(err, (size_t)errlen, "cannot load model %s: cannot read the file", path);
      return GAIT_E_MODEL;
    }
    char *xml = with_hfield(text, w, err, errlen);
    free(text);
    if (!xml) return GAIT_E_MODEL;
    mjVFS *vfs = malloc(sizeof *vfs);
    const int len = (int)strlen(xml);
    if (vfs) {
      mj_defaultVFS(vfs);
      if (!mj_makeEmptyFileVFS(vfs, base_name(path), len)) {
        memcpy(vfs->filedata[vfs->nfile - 1], xml, (size_t)len);
        rc = gait_mjcf_parse(path, vfs, &m, err, errlen);
      }
      mj_deleteVFS(vfs);
      free(vfs);
    }
    free(xml);
    if (m) {
      const int hf = mj_name2id(m, mjOBJ_HFIELD, SIM_GROUND_NAME);
      if (hf >= 0 && (rc = fill_hfield(m, hf, shape_of(w).zmin, w, NULL))) { mj_deleteModel(m); return rc; }
    }
  }
  if (!m) {
    if (!rc && err && errlen > 0) snprintf(err, (size_t)errlen, "cannot load model %s: out of memory", path);
    return rc ? rc : GAIT_E_NOMEM;
  }
  *out = m;
  return GAIT_OK;
}

/* --- the world on a plant's model ------------------------------------------------------------------- */

static int model_error(char *err, int errlen, const char *what) {
  if (err && errlen > 0) snprintf(err, (size_t)errlen, "the plant model %s", what);
  return GAIT_E_MODEL;
}

int sim_world_apply(gait_plant *p, char *err, int errlen) {
  mjModel *m = p->m;
  const gait_world *w = &p->w;
  uint64_t rng = w->seed ^ 0x626f6479ull;  /* "body" */
  /* masses and inertias, then centres of mass (the world body keeps its zero mass) */
  for (int b = 1; b < m->nbody; b++) {
    double s = w->mass_scale;
    if (w->mass_rand > 0) s *= 1 + w->mass_rand * (2 * gait_rng_uniform(&rng) - 1);
    if (s != 1) {
      m->body_mass[b] *= s;
      for (int k = 0; k < 3; k++) m->body_inertia[3 * b + k] *= s;
    }
  }
  if (w->com_rand > 0)
    for (int b = 1; b < m->nbody; b++)
      for (int k = 0; k < 3; k++) m->body_ipos[3 * b + k] += w->com_rand * (2 * gait_rng_uniform(&rng) - 1);
  if (w->enc_offset > 0)
    for (int j = 0; j < GAIT_NJ; j++) p->enc_off[j] = w->enc_offset * (2 * gait_rng_uniform(&rng) - 1);
  if (w->damping_scale != 1) for (int i = 0; i < m->nv; i++) m->dof_damping[i] *= w->damping_scale;
  if (w->armature_scale != 1) for (int i = 0; i < m->nv; i++) m->dof_armature[i] *= w->armature_scale;
  if (w->torque_scale != 1) for (int i = 0; i < 2 * m->nu; i++) m->actuator_ctrlrange[i] *= w->torque_scale;
  /* the soles: their contact spheres, and their friction on the ground (predefined pairs and geoms) */
  p->nsole = 0;
  for (int g = 0; g < m->ngeom; g++) {
    const char *name = mj_id2name(m, mjOBJ_GEOM, g);
    if (name && strstr(name, "sole") && m->geom_type[g] == mjGEOM_SPHERE && p->nsole < SIM_SOLES_MAX)
      p->sole[p->nsole++] = g;
  }
  if (w->friction != 0) {
    if (!p->nsole) return model_error(err, errlen, "has no sole spheres (geoms named *sole*) for the friction");
    for (int k = 0; k < p->nsole; k++) m->geom_friction[3 * p->sole[k]] = w->friction;
    for (int i = 0; i < m->npair; i++)
      for (int k = 0; k < p->nsole; k++)
        if (m->pair_geom1[i] == p->sole[k] || m->pair_geom2[i] == p->sole[k]) {
          m->pair_friction[5 * i] = m->pair_friction[5 * i + 1] = w->friction;
          break;
        }
  }
  /* the ground */
  p->ground = sim_world_ground_kind(w);
  p->floor_geom = mj_name2id(m, mjOBJ_GEOM, "floor");
  p->hfield = -1;
  /* a model loaded with a heightfield ground keeps it, whatever the world's ground: flat or a plane is
   * drawn in it */
  const int hf_id = mj_name2id(m, mjOBJ_HFIELD, SIM_GROUND_NAME);
  if (p->floor_geom >= 0 && hf_id >= 0 && m->geom_type[p->floor_geom] == mjGEOM_HFIELD &&
      m->geom_dataid[p->floor_geom] == hf_id)
    p->ground = GROUND_HFIELD;
  if (p->ground == GROUND_FLAT) return GAIT_OK;
  if (p->floor_geom < 0) return model_error(err, errlen, "has no geom named floor for the ground");
  if (p->ground == GROUND_PLANE) {
    if (m->geom_type[p->floor_geom] != mjGEOM_PLANE) return model_error(err, errlen, "floor is not a plane");
    /* the plane z = x tan(pitch) + y tan(roll) through the floor's origin: its normal (-tan p, -tan r, 1)
     * is the geom's z axis, reached by the smallest rotation from the world's */
    p->tan_p = tan(w->slope_pitch);
    p->tan_r = tan(w->slope_roll);
    double n[3] = {-p->tan_p, -p->tan_r, 1}, z[3] = {0, 0, 1}, axis[3];
    mju_normalize3(n);
    mju_cross(axis, z, n);
    const double s = mju_normalize3(axis), angle = atan2(s, n[2]);
    double *q = m->geom_quat + 4 * p->floor_geom;
    if (s > 0) mju_axisAngle2Quat(q, axis, angle);
    for (int k = 0; k < 3; k++) m->geom_pos[3 * p->floor_geom + k] = 0;
    m->geom_sameframe[p->floor_geom] = 0;  /* else MuJoCo's kinematics copies the world body's frame */
    return GAIT_OK;
  }
  p->hfield = mj_name2id(m, mjOBJ_HFIELD, SIM_GROUND_NAME);
  const hfield_shape sh = shape_of(w);
  /* the model's heightfield: this world's grid, and an elevation range that holds its ground (its own,
   * or a wider one's: gait_plant_set_world) */
  const double zmin = p->floor_geom >= 0 ? m->geom_pos[3 * p->floor_geom + 2] : 0, tol = 1e-9 * (1 + sh.zmax - sh.zmin);
  if (p->hfield < 0 || m->geom_type[p->floor_geom] != mjGEOM_HFIELD || m->geom_dataid[p->floor_geom] != p->hfield ||
      m->hfield_nrow[p->hfield] != sh.n || m->hfield_ncol[p->hfield] != sh.n ||
      m->hfield_size[4 * p->hfield] != sh.extent || sh.zmin < zmin - tol ||
      sh.zmax > zmin + m->hfield_size[4 * p->hfield + 2] + tol)
    return model_error(err, errlen, "was not loaded with this world's ground (gait_world_load)");
  if (sim_world_lattice_points(w) > p->nlattice) return model_error(err, errlen, "has no room for this world's rough ground");
  return fill_hfield(m, p->hfield, zmin, w, p->lattice);
}
