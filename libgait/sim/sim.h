/* The simulation layer's insides, shared by plant.c (the plant), world.c (the world: loading, the
 * model's perturbations, the ground) and adapter.c (a plant MJCF that is not the reduced layout). */
#ifndef GAIT_SIM_H
#define GAIT_SIM_H
#include <mujoco/mujoco.h>
#include "gait/plant.h"

#define SIM_GROUND_NAME "gait-ground"  /* the heightfield asset that replaces a `floor` plane */
#define SIM_SOLES_MAX 64

enum { GROUND_FLAT = 0, GROUND_PLANE = 1, GROUND_HFIELD = 2 };

/* The adapter's map from the plant MJCF onto the reduced layout, and its working memory. */
typedef struct {
  int base_q, base_v;          /* the free joint's qpos and dof addresses */
  int jq[GAIT_NJ], jv[GAIT_NJ];  /* each reduced joint's qpos and dof address */
  int act[GAIT_NU];            /* each motor's plant actuator */
  int nlink;                   /* motors whose actuator drives another joint than the reduced one */
  int link_motor[GAIT_NU];     /* those motors */
  int link_dof[GAIT_NU];       /* the dof their actuator drives */
  int nconn, *conn;            /* the active connect equalities */
  int ndep, *dep;              /* the dofs that are neither the base nor a reduced joint */
  int *dep_of;                 /* nv: index in dep, or -1 */
  double *key;                 /* nq: the "stand" keyframe (or qpos0), where reset's solve starts */
  double *jacp, *jacr, *C, *r, *A, *AAt, *y, *x, *dq; /* jacp 2 x 3nv; C 3nconn x nv; A 3nconn x ndep */
  double J[GAIT_NU * GAIT_NU]; /* d(actuated joint)/d(reduced joint) of the linkage motors, row-major */
  /* the passive joints' rates with the springs held (sim_adapter_read) */
  int nspring;                 /* joints with a stiffness (shin, heel spring): their rates are taken as 0 */
  int *held;                   /* nv: 1 for a spring's dof */
  int npass, pass[GAIT_NJ];    /* the reduced joints that no motor drives (shin, tarsus) */
  int nfree, *free_dof;        /* the dofs solved from the loops: dep and passive, less the springs */
  double *B, *BBt, *bv, *bx;   /* B 3nconn x nfree */
  mjData *kin;                 /* kinematics at the state being read */
} sim_adapter;

struct gait_plant {
  mjModel *m;
  mjData *d;
  gait_world w;
  int base_body;
  int pert_body;      /* viewer perturbation (gait_plant_set_perturb), -1: none */
  double pert[6];
  int staged;         /* position and velocity stages done at the current state (mj_step1) */
  double *qpos_pre;   /* nq: qpos before mj_step1, whose kinematics normalise the quaternions in
                         place: the state reported while staged, as without staging */
  unsigned long matched_model;  /* gait_tick_plant: the serial of the controller model compared with ours */
  int matched;                  /* and whether the two are identical */
  int adapted;                  /* the adapter maps the plant (else the reduced layout, as it is) */
  sim_adapter ad;
  /* the world */
  int exact;                    /* the sensors report the true state */
  double *ring;                 /* the delay line: delay_ticks x GAIT_NU torques */
  int ring_head;
  double applied[GAIT_NU];      /* joint torques being applied */
  uint64_t noise_seed, rng_sensor, rng_torque;
  double enc_off[GAIT_NJ];
  double nz_q[GAIT_NJ], nz_qd[GAIT_NJ], nz_rot[3], nz_gyro[3], nz_vel[3];
  /* the ground */
  int ground;                   /* GROUND_* */
  double tan_p, tan_r;          /* the plane's slope */
  int hfield, floor_geom;
  int nsole, sole[SIM_SOLES_MAX];  /* sole contact spheres (names containing "sole") */
  double *lattice;              /* the rough ground's lattice (nlattice values), made with the plant */
  int nlattice;
  /* gait_plant_set_world */
  gait_world made;              /* the world the plant was made in: the bounds of a later one */
  int reworlded;                /* gait_plant_set_world has run */
  int changed_model;            /* the world set changes the model: the plant never matches a controller's */
};

/* world.c */
int sim_world_ground_kind(const gait_world *w);
/* The model's perturbations (masses, CoM, friction, damping, armature, torque limits) and the ground
 * (plane tilt, heightfield data) on p->m, before p->d is made or on the model restored from its parse
 * (gait_plant_set_world); GAIT_E_MODEL with a reason if the model lacks what the world needs. */
int sim_world_apply(gait_plant *p, char *err, int errlen);
/* The rough ground's lattice size (0 without rough ground). */
int sim_world_lattice_points(const gait_world *w);
double sim_ground_height(const gait_plant *p, double x, double y);

/* adapter.c */
/* Maps the plant's model onto the reduced layout by name (GAIT_E_MODEL and a reason when it cannot)
 * and allocates the adapter's memory; p->adapted is set when the map is needed. */
int sim_adapter_make(gait_plant *p, char *err, int errlen);
void sim_adapter_free(sim_adapter *a);
/* Writes the reduced qpos/qvel into the plant's full state, solving the other joints to close the loops. */
void sim_adapter_reset(gait_plant *p, const double qpos[GAIT_NQ], const double qvel[GAIT_NV]);
/* The reduced state from the plant's qpos_full and qvel: the joints' positions as their encoders read
 * them; the passive joints' rates (shin, tarsus) as the loops give them from the other joints' rates
 * with every spring held (a spring's own rate 0), since the reduced layout has no spring motion. */
void sim_adapter_read(const gait_plant *p, const double *qpos_full, double qpos[GAIT_NQ], double qvel[GAIT_NV]);
/* ctrl for the 20 joint torques tau at the current (staged) state; applied receives what they give. */
void sim_adapter_torque(gait_plant *p, const double tau[GAIT_NU], double applied[GAIT_NU]);

#endif
