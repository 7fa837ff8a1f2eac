/* Helpers shared by libgait's sources; not part of the public API. */
#ifndef GAIT_INTERNAL_H
#define GAIT_INTERNAL_H
#ifdef __cplusplus
extern "C" {
#endif
/* MuJoCo's parser errors span lines; callers print errors as one line. */
void gait_flatten_message(char *s);
/* The plant's MuJoCo data when gait_plant_prepare has run since the last step, else NULL. */
struct gait_plant;
struct mjData_;
struct mjData_ *gait_plant_staged_data(struct gait_plant *p);
/* A number no other plant made in this process has (from 1). */
unsigned long gait_plant_serial(const struct gait_plant *p);
#ifdef __cplusplus
}
#endif
#endif
