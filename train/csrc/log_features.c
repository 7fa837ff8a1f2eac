/* log_features: the encoder input x (gait/features.h) for every row of a `gaitctl sim --log` CSV.
 * `python -m train collect` runs it on each gait's log: the log holds the state (qpos, qvel) and the
 * stance foot; MuJoCo forward kinematics of the logged qpos gives the stance sole's pose (site
 * left-foot / right-foot, as the controller's robot terms use), and libgait's own gait_features
 * turns state + sole position + sole yaw into x, so the dataset and the controller share one
 * definition of the features.
 *
 *   log_features MODEL.xml LOG.csv OUT.csv
 *
 * OUT.csv: a header (x_ + feature name), then the 61 values of x per log row.
 * Exit 0 ok, 1 on any error (one line on stderr). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <mujoco/mujoco.h>
#include "gait/features.h"
#include "gait/status.h"

#define NQ 31
#define NV 30
#define MAXCOL 512

static int die(const char *msg, const char *arg) {
  fprintf(stderr, "log_features: %s%s%s\n", msg, arg ? ": " : "", arg ? arg : "");
  return 1;
}

int main(int argc, char **argv) {
  if (argc != 4) return die("usage: log_features MODEL.xml LOG.csv OUT.csv", NULL);
  char err[500] = "";
  mjModel *m = mj_loadXML(argv[1], NULL, err, sizeof err);
  if (!m) return die(err, argv[1]);
  if (m->nq != NQ) { mj_deleteModel(m); return die("model nq is not 31", argv[1]); }
  int site[2] = {mj_name2id(m, mjOBJ_SITE, "left-foot"), mj_name2id(m, mjOBJ_SITE, "right-foot")};
  if (site[0] < 0 || site[1] < 0) { mj_deleteModel(m); return die("model has no site left-foot/right-foot", argv[1]); }
  mjData *d = mj_makeData(m);
  FILE *in = fopen(argv[2], "r"), *out = fopen(argv[3], "w");
  if (!d || !in || !out) return die("cannot open", !in ? argv[2] : argv[3]);

  /* header: the state columns are the 31 q_* and the 30 qd_* in order, the stance column "stance" */
  static char line[1 << 16];
  if (!fgets(line, sizeof line, in)) return die("empty log", argv[2]);
  int qcol[NQ], vcol[NV], nq = 0, nv = 0, scol = -1, ncol = 0;
  for (char *tok = strtok(line, ",\r\n"); tok; tok = strtok(NULL, ",\r\n"), ncol++) {
    if (!strncmp(tok, "q_", 2)) { if (nq < NQ) qcol[nq] = ncol; nq++; }
    if (!strncmp(tok, "qd_", 3)) { if (nv < NV) vcol[nv] = ncol; nv++; }
    if (!strcmp(tok, "stance")) scol = ncol;
  }
  if (nq != NQ || nv != NV || scol < 0 || ncol > MAXCOL)
    return die("log header needs 31 q_*, 30 qd_* columns and a stance column", argv[2]);

  static const char *names[61] = {
    "base_x", "base_y", "base_z", "quat_w", "quat_x", "quat_y", "quat_z",
    "l_hip_roll", "l_hip_yaw", "l_hip_pitch", "l_knee", "l_shin", "l_tarsus", "l_toe_pitch", "l_toe_roll",
    "l_shoulder_roll", "l_shoulder_pitch", "l_shoulder_yaw", "l_elbow",
    "r_hip_roll", "r_hip_yaw", "r_hip_pitch", "r_knee", "r_shin", "r_tarsus", "r_toe_pitch", "r_toe_roll",
    "r_shoulder_roll", "r_shoulder_pitch", "r_shoulder_yaw", "r_elbow",
    "base_vx", "base_vy", "base_vz", "base_wx", "base_wy", "base_wz",
    "l_hip_roll_vel", "l_hip_yaw_vel", "l_hip_pitch_vel", "l_knee_vel", "l_shin_vel", "l_tarsus_vel",
    "l_toe_pitch_vel", "l_toe_roll_vel", "l_shoulder_roll_vel", "l_shoulder_pitch_vel", "l_shoulder_yaw_vel",
    "l_elbow_vel", "r_hip_roll_vel", "r_hip_yaw_vel", "r_hip_pitch_vel", "r_knee_vel", "r_shin_vel",
    "r_tarsus_vel", "r_toe_pitch_vel", "r_toe_roll_vel", "r_shoulder_roll_vel", "r_shoulder_pitch_vel",
    "r_shoulder_yaw_vel", "r_elbow_vel"};
  for (int i = 0; i < 61; i++) fprintf(out, "%sx_%s", i ? "," : "", names[i]);
  fprintf(out, "\n");
  long row = 0;
  double v[MAXCOL], qvel[NV], x[61];
  while (fgets(line, sizeof line, in)) {
    if (line[0] == '\n' || line[0] == '\r' || line[0] == 0) continue;
    row++;
    int c = 0;
    char *p = line, *end;
    for (; c < ncol; c++) {
      v[c] = strtod(p, &end);
      if (end == p) break;
      p = end;
      if (*p == ',') p++;
    }
    if (c != ncol) { fprintf(stderr, "log_features: %s: row %ld has %d readable columns, expected %d\n", argv[2], row, c, ncol); return 1; }
    for (int i = 0; i < NQ; i++) d->qpos[i] = v[qcol[i]];
    for (int i = 0; i < NV; i++) qvel[i] = v[vcol[i]];
    int st = (int)v[scol];
    if (st != 0 && st != 1) { fprintf(stderr, "log_features: %s: row %ld: stance %g is not 0 or 1\n", argv[2], row, v[scol]); return 1; }
    mj_kinematics(m, d);  /* positions and frames only: no velocities, no dynamics */
    double yaw;
    int rc = gait_yaw_from_xmat(d->site_xmat + 9 * site[st], &yaw);
    if (!rc) rc = gait_features(d->qpos, qvel, d->site_xpos + 3 * site[st], yaw, x);
    if (rc) { fprintf(stderr, "log_features: %s: row %ld: %s\n", argv[2], row, gait_strerror(rc)); return 1; }
    for (int i = 0; i < 61; i++) fprintf(out, "%s%.17g", i ? "," : "", x[i]);
    fprintf(out, "\n");
  }
  int bad = ferror(in) || fclose(out) != 0;
  fclose(in);
  mj_deleteData(d);
  mj_deleteModel(m);
  if (bad) return die("read/write error", argv[3]);
  return 0;
}
