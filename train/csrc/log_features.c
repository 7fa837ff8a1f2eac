/* stance_fk: the stance sole's pose for every row of a `gaitctl sim --log` CSV, by MuJoCo forward
 * kinematics of the logged qpos. `python -m train collect` runs it when a log lacks the encoder
 * input, and builds the stance-foot-frame features from its output (train/features.py).
 *
 *   stance_fk MODEL.xml LOG.csv OUT.csv
 *
 * OUT.csv: a header, then per log row the stance sole site (left-foot / right-foot, chosen by the
 * log's stance column: 0 left, 1 right): position (3, world) and rotation matrix (9, row-major,
 * columns = site axes), and the same for the other foot. Exit 0 ok, 1 on any error (one line). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <mujoco/mujoco.h>

#define NQ 31
#define MAXCOL 512

static int die(const char *msg, const char *arg) {
  fprintf(stderr, "stance_fk: %s%s%s\n", msg, arg ? ": " : "", arg ? arg : "");
  return 1;
}

int main(int argc, char **argv) {
  if (argc != 4) return die("usage: stance_fk MODEL.xml LOG.csv OUT.csv", NULL);
  char err[500] = "";
  mjModel *m = mj_loadXML(argv[1], NULL, err, sizeof err);
  if (!m) return die(err, argv[1]);
  if (m->nq != NQ) { mj_deleteModel(m); return die("model nq is not 31", argv[1]); }
  int site[2] = {mj_name2id(m, mjOBJ_SITE, "left-foot"), mj_name2id(m, mjOBJ_SITE, "right-foot")};
  if (site[0] < 0 || site[1] < 0) { mj_deleteModel(m); return die("model has no site left-foot/right-foot", argv[1]); }
  mjData *d = mj_makeData(m);
  FILE *in = fopen(argv[2], "r"), *out = fopen(argv[3], "w");
  if (!d || !in || !out) return die("cannot open", !in ? argv[2] : argv[3]);

  /* header: the qpos columns are the 31 named q_* in order, the stance column is "stance" */
  static char line[1 << 16];
  if (!fgets(line, sizeof line, in)) return die("empty log", argv[2]);
  int qcol[NQ], nq = 0, scol = -1, ncol = 0;
  for (char *tok = strtok(line, ",\r\n"); tok; tok = strtok(NULL, ",\r\n"), ncol++) {
    if (!strncmp(tok, "q_", 2) && nq < NQ + 1) { if (nq < NQ) qcol[nq] = ncol; nq++; }
    if (!strcmp(tok, "stance")) scol = ncol;
  }
  if (nq != NQ || scol < 0 || ncol > MAXCOL) return die("log header needs 31 q_* columns and a stance column", argv[2]);

  fprintf(out, "stance");
  const char *who[2] = {"st", "sw"};
  for (int f = 0; f < 2; f++) {
    for (int i = 0; i < 3; i++) fprintf(out, ",%s_p%d", who[f], i);
    for (int i = 0; i < 9; i++) fprintf(out, ",%s_R%d", who[f], i);
  }
  fprintf(out, "\n");
  long row = 0;
  double v[MAXCOL];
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
    if (c != ncol) { fprintf(stderr, "stance_fk: %s: row %ld has %d readable columns, expected %d\n", argv[2], row, c, ncol); return 1; }
    for (int i = 0; i < NQ; i++) d->qpos[i] = v[qcol[i]];
    int st = (int)v[scol];
    if (st != 0 && st != 1) { fprintf(stderr, "stance_fk: %s: row %ld: stance %g is not 0 or 1\n", argv[2], row, v[scol]); return 1; }
    mj_kinematics(m, d);  /* positions and frames only: no velocities, no dynamics */
    fprintf(out, "%d", st);
    for (int f = 0; f < 2; f++) {
      int s = site[f == 0 ? st : 1 - st];
      for (int i = 0; i < 3; i++) fprintf(out, ",%.17g", d->site_xpos[3 * s + i]);
      for (int i = 0; i < 9; i++) fprintf(out, ",%.17g", d->site_xmat[9 * s + i]);
    }
    fprintf(out, "\n");
  }
  int bad = ferror(in) || fclose(out) != 0;
  fclose(in);
  mj_deleteData(d);
  mj_deleteModel(m);
  if (bad) return die("read/write error", argv[3]);
  return 0;
}
