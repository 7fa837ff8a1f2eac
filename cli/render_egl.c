/* A headless OpenGL context for MuJoCo's offscreen renderer: EGL needs no display server. Mesa's
 * surfaceless platform renders in software (llvmpipe) when there is no GPU; a GPU driver's EGL
 * device platform and the default display are the fallbacks. MuJoCo draws into its own offscreen
 * framebuffer, so the context needs no surface when EGL_KHR_surfaceless_context is there; else a
 * 1x1 pbuffer. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <EGL/egl.h>
#include <EGL/eglext.h>
#include "render_priv.h"

struct render_egl {
  EGLDisplay dpy;
  EGLContext ctx;
  EGLSurface surf;
};

static const char *egl_errname(EGLint e) {
  switch (e) {
    case EGL_NOT_INITIALIZED: return "EGL_NOT_INITIALIZED";
    case EGL_BAD_ALLOC: return "EGL_BAD_ALLOC";
    case EGL_BAD_CONFIG: return "EGL_BAD_CONFIG";
    case EGL_BAD_DISPLAY: return "EGL_BAD_DISPLAY";
    case EGL_BAD_MATCH: return "EGL_BAD_MATCH";
    case EGL_BAD_PARAMETER: return "EGL_BAD_PARAMETER";
    case EGL_BAD_ATTRIBUTE: return "EGL_BAD_ATTRIBUTE";
    default: return "EGL error";
  }
}

/* Initialised displays to try, best first; returns how many. */
static int candidate_displays(EGLDisplay *out, int max) {
  int n = 0;
  const char *cext = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  PFNEGLGETPLATFORMDISPLAYEXTPROC get_platform_display =
    (PFNEGLGETPLATFORMDISPLAYEXTPROC)eglGetProcAddress("eglGetPlatformDisplayEXT");
  if (cext && get_platform_display && strstr(cext, "EGL_MESA_platform_surfaceless") && n < max) {
    EGLDisplay d = get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, NULL);
    if (d != EGL_NO_DISPLAY) out[n++] = d;
  }
  PFNEGLQUERYDEVICESEXTPROC query_devices = (PFNEGLQUERYDEVICESEXTPROC)eglGetProcAddress("eglQueryDevicesEXT");
  if (cext && get_platform_display && query_devices && strstr(cext, "EGL_EXT_platform_device")) {
    EGLDeviceEXT dev[4];
    EGLint ndev = 0;
    if (query_devices(4, dev, &ndev))
      for (EGLint i = 0; i < ndev && n < max; i++) {
        EGLDisplay d = get_platform_display(EGL_PLATFORM_DEVICE_EXT, dev[i], NULL);
        if (d != EGL_NO_DISPLAY) out[n++] = d;
      }
  }
  if (n < max) {
    EGLDisplay d = eglGetDisplay(EGL_DEFAULT_DISPLAY);
    if (d != EGL_NO_DISPLAY) out[n++] = d;
  }
  return n;
}

static int try_display(render_egl *g, EGLDisplay dpy, char *why, size_t whylen) {
  EGLint major, minor;
  if (!eglInitialize(dpy, &major, &minor)) {
    snprintf(why, whylen, "eglInitialize: %s", egl_errname(eglGetError()));
    return -1;
  }
  const EGLint attrs[] = {EGL_SURFACE_TYPE, EGL_PBUFFER_BIT, EGL_RED_SIZE, 8, EGL_GREEN_SIZE, 8,
                          EGL_BLUE_SIZE, 8, EGL_ALPHA_SIZE, 8, EGL_DEPTH_SIZE, 24, EGL_STENCIL_SIZE, 8,
                          EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE};
  EGLConfig cfg;
  EGLint ncfg = 0;
  if (!eglChooseConfig(dpy, attrs, &cfg, 1, &ncfg) || ncfg < 1) {
    snprintf(why, whylen, "no RGBA8/depth24 OpenGL config");
    eglTerminate(dpy);
    return -1;
  }
  /* MuJoCo 2.2's renderer uses the compatibility profile, which EGL gives by default */
  if (!eglBindAPI(EGL_OPENGL_API)) {
    snprintf(why, whylen, "eglBindAPI(EGL_OPENGL_API): %s", egl_errname(eglGetError()));
    eglTerminate(dpy);
    return -1;
  }
  EGLContext ctx = eglCreateContext(dpy, cfg, EGL_NO_CONTEXT, NULL);
  if (ctx == EGL_NO_CONTEXT) {
    snprintf(why, whylen, "eglCreateContext: %s", egl_errname(eglGetError()));
    eglTerminate(dpy);
    return -1;
  }
  EGLSurface surf = EGL_NO_SURFACE;
  const char *dext = eglQueryString(dpy, EGL_EXTENSIONS);
  if (!(dext && strstr(dext, "EGL_KHR_surfaceless_context"))) {
    const EGLint pb[] = {EGL_WIDTH, 1, EGL_HEIGHT, 1, EGL_NONE};
    surf = eglCreatePbufferSurface(dpy, cfg, pb);
  }
  if (!eglMakeCurrent(dpy, surf, surf, ctx)) {
    snprintf(why, whylen, "eglMakeCurrent: %s", egl_errname(eglGetError()));
    if (surf != EGL_NO_SURFACE) eglDestroySurface(dpy, surf);
    eglDestroyContext(dpy, ctx);
    eglTerminate(dpy);
    return -1;
  }
  g->dpy = dpy;
  g->ctx = ctx;
  g->surf = surf;
  return 0;
}

int render_egl_open(render_egl **out, char *err, int errlen) {
  *out = NULL;
  render_egl *g = calloc(1, sizeof *g);
  if (!g) { snprintf(err, (size_t)errlen, "out of memory"); return -1; }
  EGLDisplay cand[6];
  int n = candidate_displays(cand, 6);
  char why[160] = "no EGL display (is libegl-mesa0 installed?)";
  for (int i = 0; i < n; i++)
    if (try_display(g, cand[i], why, sizeof why) == 0) { *out = g; return 0; }
  snprintf(err, (size_t)errlen, "cannot create an OpenGL context with EGL: %s", why);
  free(g);
  return -1;
}

void render_egl_close(render_egl *g) {
  if (!g) return;
  eglMakeCurrent(g->dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  if (g->surf != EGL_NO_SURFACE) eglDestroySurface(g->dpy, g->surf);
  eglDestroyContext(g->dpy, g->ctx);
  eglTerminate(g->dpy);
  free(g);
}
