/* Rendering pieces of `gaitctl sim --video/--viewer`, shared by cli/sim_view.c and cli/render_*.c. */
#ifndef GAITCTL_RENDER_PRIV_H
#define GAITCTL_RENDER_PRIV_H
#include <mujoco/mujoco.h>
#include "cli.h"

/* Headless OpenGL context (EGL, Mesa's surfaceless platform first): cli/render_egl.c.
 * Returns 0 with the context current, or -1 with a one-line reason in err. */
typedef struct render_egl render_egl;
int render_egl_open(render_egl **g, char *err, int errlen);
void render_egl_close(render_egl *g);

/* What the offscreen video and the window draw from: cli/sim_view.c. */
typedef struct {
  const mjModel *m; /* the plant's: only read */
  mjModel mv;       /* a shallow copy (shares m's arrays) with our offscreen size and lighting */
  const mjData *d;  /* the plant's: only read */
  mjData *dv;       /* a copy drawn from: mjv_updateScene wants a writable mjData (scratch stack) */
  mjvScene scn;
  mjvCamera cam;
  mjvOption opt;
  mjvPerturb pert;
  mjrContext con;
  int base_body;
  int floor_textured; /* else we draw grid lines so that motion shows under a following camera */
} render_scene;
/* Scene for the plant's current state plus the push arrow, rendered into viewport and overlaid
 * with time, speeds and push. `extra` (may be NULL) is a second overlay block, bottom left. */
void render_draw(render_scene *r, mjrRect viewport, const sim_view_overlay *ov, const char *extra);

/* Interactive window (GLFW): cli/render_viewer.c. */
typedef struct render_viewer render_viewer;
/* Needs a display; returns CLI_OK with the window's GL context current, else CLI_USAGE after
 * printing a one-line reason. */
int render_viewer_open(render_viewer **w, int width, int height);
/* After render_viewer_open and mjr_makeContext: hooks the scene to the window. */
void render_viewer_attach(render_viewer *w, render_scene *r);
/* One control tick: events, pacing to real time (times the speed factor), drawing at ~60 Hz,
 * pausing, stepping and the mouse perturbation. Returns 1 when the window was closed. */
int render_viewer_tick(render_viewer *w, struct gait_plant *plant, const sim_view_overlay *ov);
/* Makes the window's context current again (after offscreen work). */
void render_viewer_make_current(render_viewer *w);
void render_viewer_close(render_viewer *w);
#endif
