/* Helpers shared by libgait's sources; not part of the public API. */
#ifndef GAIT_INTERNAL_H
#define GAIT_INTERNAL_H
#ifdef __cplusplus
extern "C" {
#endif
/* MuJoCo's parser errors span lines; callers print errors as one line. */
void gait_flatten_message(char *s);
#ifdef __cplusplus
}
#endif
#endif
