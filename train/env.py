"""Thin ctypes binding of libgait's training environment (libgait/include/gait/env.h).

The simulation, the controller, the observation (the compiled encoder) and the reward all run in C;
this module only moves numpy arrays in and out. `Envs` is a batch stepped in parallel in C (one
thread per environment, at most gait_tsc_capacity() = 8 per process).

    envs = Envs(n=2, latent=2, lib="build/libgait_env.so")
    obs = envs.reset(seed=0)                  # (n, N + 8); Envs(..., layout="turn"): (n, N + 9)
    obs, rew, done, final_obs, info = envs.step(actions)   # actions (n, 4)
    envs.expert                               # ALIP's action for the last returned obs (n, 4)
"""
import ctypes as C
import json
import os
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent


class World(C.Structure):
    """gait_world (libgait/include/gait/plant.h): the simulated robot's world, field for field."""
    _fields_ = [("seed", C.c_uint64), ("mass_scale", C.c_double), ("mass_rand", C.c_double),
                ("com_rand", C.c_double), ("friction", C.c_double), ("damping_scale", C.c_double),
                ("armature_scale", C.c_double), ("torque_scale", C.c_double), ("delay_ticks", C.c_int),
                ("torque_noise", C.c_double), ("enc_noise", C.c_double), ("enc_bias", C.c_double),
                ("enc_offset", C.c_double), ("enc_vel_noise", C.c_double), ("ori_noise", C.c_double),
                ("ori_bias", C.c_double * 3), ("gyro_noise", C.c_double), ("gyro_bias", C.c_double * 3),
                ("vel_noise", C.c_double), ("vel_bias", C.c_double * 3), ("slope_pitch", C.c_double),
                ("slope_roll", C.c_double), ("step_height", C.c_double), ("step_distance", C.c_double),
                ("rough_amplitude", C.c_double), ("rough_wavelength", C.c_double),
                ("ground_extent", C.c_double), ("ground_cell", C.c_double)]


class Range(C.Structure):
    """gait_env_range: [lo, hi] of a per-episode draw (both 0: not drawn)."""
    _fields_ = [("lo", C.c_double), ("hi", C.c_double)]


# gait_env_rand's ranges, in its order (libgait/include/gait/env.h)
RAND_PUSH = ["push_force", "push_dir", "push_onset", "push_dur", "push_phase"]
RAND_WORLD = ["mass_scale", "mass_rand", "com_rand", "friction", "delay_ticks", "enc_noise", "enc_bias",
              "gyro_noise", "gyro_bias", "vel_noise", "vel_bias", "ori_noise", "ori_bias", "slope_pitch",
              "slope_roll", "rough_amplitude"]
RAND_RANGES = RAND_PUSH + RAND_WORLD


class Rand(C.Structure):
    """gait_env_rand: per-episode pushes and worlds, and the curriculum's scale."""
    _fields_ = ([("scale", C.c_double), ("ramp_samples", C.c_double), ("push_prob", C.c_double)] +
                [(f, Range) for f in RAND_RANGES])


class Draw(C.Structure):
    """gait_env_draw: what an episode drew."""
    _fields_ = [("scale", C.c_double), ("push", C.c_int), ("push_force", C.c_double * 2),
                ("push_onset", C.c_double), ("push_dur", C.c_double), ("push_phase", C.c_double),
                ("push_start", C.c_double), ("world", World)]


class EnvConfig(C.Structure):
    _fields_ = [("model_path", C.c_char_p), ("latent_n", C.c_int), ("policy_layout", C.c_int), ("max_steps", C.c_int),
                ("init_q_std", C.c_double), ("init_v_std", C.c_double), ("init_alip_steps", C.c_int), ("expert_integral", C.c_double),
                ("expert_vx_ff", C.c_double * 17),
                ("vx_min", C.c_double), ("vx_max", C.c_double), ("vy_min", C.c_double), ("vy_max", C.c_double),
                ("wz_min", C.c_double), ("wz_max", C.c_double),
                ("cmd_change_prob", C.c_double), ("cmd_hold_prob", C.c_double), ("vx_weights", C.c_double * 8),
                ("height_min", C.c_double), ("height_max", C.c_double), ("height_rate", C.c_double),
                ("w_v", C.c_double), ("w_L", C.c_double), ("w_a", C.c_double),
                ("v_sigma", C.c_double), ("w_clamp", C.c_double),
                ("action_bound", C.c_double * 4), ("wait_spin_us", C.c_double), ("threads", C.c_int),
                ("plant_path", C.c_char_p), ("world", World), ("rand", Rand)]


class EnvInfo(C.Structure):
    _fields_ = [("reward", C.c_double), ("r_v", C.c_double), ("r_L", C.c_double), ("r_a", C.c_double),
                ("done", C.c_int), ("fell", C.c_int), ("truncated", C.c_int), ("error", C.c_int),
                ("steps", C.c_long), ("t", C.c_double), ("cmd", C.c_double * 2), ("vbar", C.c_double * 2),
                ("L_com", C.c_double * 3), ("base", C.c_double * 3), ("expert", C.c_double * 4),
                ("fallback_ticks", C.c_long), ("stance", C.c_int), ("step_t", C.c_double),
                ("target_clamps", C.c_long), ("retarget_limits", C.c_long),
                ("ticks", C.c_long), ("qp_iters", C.c_long)]


INFO_FIELDS = [f for f, _ in EnvInfo._fields_]
YAW_RATE_MAX = 1.0  # GAIT_YAW_RATE_MAX (gait/controller.h): the bound of a yaw-rate command, rad/s
# The policy's input layouts (gait_policy_layout, libgait/include/gait/mlp.h): name -> (the C enum, inputs
# beyond z). The paper's s = (z, e_vbar, v_d, a_prev); "turn" appends the yaw-rate command in the policy's
# frame, side * cmd_wz; "mirror" has the encoder read the state mirrored in right stance
# (gait_features_mirror), so z is one code for a state and its mirror image; "turn_mirror" is both
# (gait_latent_state_layout builds them all, for the planner and for this environment).
LAYOUTS = {"paper": (0, 8), "turn": (1, 9), "mirror": (2, 8), "turn_mirror": (3, 9)}


def obs_dim(latent, layout="paper"):
    """The policy's inputs (the environment's observation) for latent size N in this layout."""
    if layout not in LAYOUTS:
        raise ValueError(f"unknown policy layout {layout!r} (one of {', '.join(LAYOUTS)})")
    return latent + LAYOUTS[layout][1]
VX_BINS = 8  # GAIT_ENV_VX_BINS: equal bins of [vx_min, vx_max]
FF_KNOTS = 17  # GAIT_ENV_FF_KNOTS: the commands of expert_vx_ff
PRIV_DIM = 63  # GAIT_ENV_PRIV_DIM: the critic's privileged state (x, step phase, stance sign)


def default_lib():
    """$GAIT_BUILD/libgait_env.so, else build/libgait_env.so in the repository (the training layer; it
    finds libgait_sim.so and libgait.so beside itself)."""
    b = os.environ.get("GAIT_BUILD")
    return str(Path(b) / "libgait_env.so") if b else str(REPO / "build" / "libgait_env.so")


_libs = {}


def load(lib=None):
    path = str(Path(lib or default_lib()).resolve())
    if path in _libs:
        return _libs[path]
    if not Path(path).exists():
        raise FileNotFoundError(f"{path} not found: build it with `make` (or set GAIT_BUILD)")
    L = C.CDLL(path)
    P, D, I = C.POINTER, C.POINTER(C.c_double), C.POINTER(C.c_int)
    L.gait_env_config_default.argtypes = [P(EnvConfig)]
    L.gait_envs_make.argtypes = [P(EnvConfig), C.c_int, P(C.c_void_p), C.c_char_p, C.c_int]
    L.gait_envs_free.argtypes = [C.c_void_p]
    L.gait_envs_threads.argtypes = [C.c_void_p]
    L.gait_envs_reset.argtypes = [C.c_void_p, C.c_uint64, D, D]
    L.gait_envs_step.argtypes = [C.c_void_p, D, D, D, D, D, I, P(EnvInfo)]
    L.gait_env_make.argtypes = [P(EnvConfig), P(C.c_void_p), C.c_char_p, C.c_int]
    L.gait_env_free.argtypes = [C.c_void_p]
    L.gait_env_obs_dim.argtypes = [C.c_void_p]
    L.gait_env_reset.argtypes = [C.c_void_p, C.c_uint64, D, D, P(EnvInfo)]
    L.gait_env_step.argtypes = [C.c_void_p, D, D, P(EnvInfo)]
    L.gait_env_set_command.argtypes = [C.c_void_p, D]
    L.gait_envs_set_vx_weights.argtypes = [C.c_void_p, D]
    L.gait_envs_priv.argtypes = [C.c_void_p, D, D]
    L.gait_env_priv.argtypes = [C.c_void_p, D]
    L.gait_env_reward.argtypes = [P(EnvConfig), D, D, D, D, D, D]
    L.gait_env_reward.restype = C.c_double
    L.gait_fall_test.argtypes = [D, C.c_double]
    L.gait_strerror.restype = C.c_char_p
    L.gait_envs_set_rand_scale.argtypes = [C.c_void_p, C.c_double]
    L.gait_env_set_rand_scale.argtypes = [C.c_void_p, C.c_double]
    L.gait_envs_drawn.argtypes = [C.c_void_p, P(Draw), P(Draw)]
    L.gait_env_drawn.argtypes = [C.c_void_p, P(Draw)]
    L.gait_env_config_size.restype = L.gait_env_info_size.restype = L.gait_env_draw_size.restype = C.c_size_t
    for name, py in (("config", EnvConfig), ("info", EnvInfo), ("draw", Draw)):
        n = getattr(L, f"gait_env_{name}_size")()
        if n != C.sizeof(py):
            raise RuntimeError(f"{path}: gait_env_{name} is {n} bytes, train/env.py's mirror {C.sizeof(py)}: "
                               "rebuild the library (make) or update train/env.py")
    if L.gait_env_priv_dim() != PRIV_DIM:
        raise RuntimeError(f"{path}: GAIT_ENV_PRIV_DIM is {L.gait_env_priv_dim()}, train/env.py's {PRIV_DIM}")
    _libs[path] = L
    return L


def _dp(a):
    return a.ctypes.data_as(C.POINTER(C.c_double))


def set_rand(c, rand):
    """config.rand from a dict: scale, ramp_samples, push_prob, and each range of RAND_RANGES as [lo, hi]
    (a single number x: [-x, x] for push_dir and the biases and slopes, [0, x] otherwise). Unknown keys
    are refused."""
    for k, v in (rand or {}).items():
        if k in ("scale", "ramp_samples", "push_prob"):
            setattr(c.rand, k, float(v))
        elif k in RAND_RANGES:
            if isinstance(v, (int, float)):
                sym = k == "push_dir" or k.endswith("_bias") or k.startswith("slope_")
                v = (-v, v) if sym else (0, v)
            try:
                lo, hi = (float(x) for x in v)
            except (TypeError, ValueError):
                raise ValueError(f"rand: {k}: {v!r} must be a number or [lo, hi]") from None
            setattr(c.rand, k, Range(lo, hi))
        else:
            raise ValueError(f"rand: unknown field {k!r} (known: scale, ramp_samples, push_prob, "
                             f"{', '.join(RAND_RANGES)})")
    return c


def parse_rand(text):
    """A --rand JSON text (ppo, imitate; ae --landing-rand): an object of set_rand's fields and, optionally,
    "world", an object of fixed gait_world fields. Returns (rand, world), both dicts, with rand checked by
    set_rand; ValueError naming what is wrong."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"not JSON ({e})") from None
    if not isinstance(d, dict):
        raise ValueError("not a JSON object")
    world = d.pop("world", {})
    if not isinstance(world, dict):
        raise ValueError('"world" must be a JSON object of gait_world fields')
    set_rand(EnvConfig(), d)
    return d, world


def randomised(c):
    """config c draws pushes or worlds per episode."""
    return c.rand.push_prob > 0 or any(getattr(c.rand, k).lo or getattr(c.rand, k).hi for k in RAND_RANGES)


def draw_rows(d, idx):
    """Rows (dicts of plain numbers) of draw_dict d at environments idx: a 3-vector field as _x, _y, _z."""
    rows = []
    for i in idx:
        row = {}
        for k, v in d.items():
            x = v[i]
            if np.ndim(x):
                for a, y in zip(("_x", "_y", "_z"), x):
                    row[k + a] = float(y)
            else:
                row[k] = x.item() if hasattr(x, "item") else x
        rows.append(row)
    return rows


def rand_dict(c):
    """config.rand as set_rand's dict (ranges as [lo, hi]; those not drawn left out)."""
    d = {"scale": c.rand.scale, "ramp_samples": c.rand.ramp_samples, "push_prob": c.rand.push_prob}
    for k in RAND_RANGES:
        r = getattr(c.rand, k)
        if r.lo or r.hi:
            d[k] = [r.lo, r.hi]
    return d


def config(lib=None, rand=None, **kw):
    L = load(lib)
    c = EnvConfig()
    L.gait_env_config_default(C.byref(c))
    set_rand(c, rand)
    for k, v in kw.items():
        if k == "action_bound":
            c.action_bound = (C.c_double * 4)(*v)
        elif k == "vx_weights":
            c.vx_weights = (C.c_double * VX_BINS)(*v)
        elif k == "expert_vx_ff":
            if len(v) != FF_KNOTS:
                raise ValueError(f"expert_vx_ff: {FF_KNOTS} values, not {len(v)}")
            c.expert_vx_ff = (C.c_double * FF_KNOTS)(*v)
        elif k == "layout":  # the policy's input layout by name (LAYOUTS)
            obs_dim(2, v)
            c.policy_layout = LAYOUTS[v][0]
        elif k in ("model_path", "plant_path"):
            setattr(c, k, (v if isinstance(v, bytes) else str(v).encode()) if v else None)
        elif k == "world" and isinstance(v, dict):  # fields over the default world (else a World)
            for f, x in v.items():
                if f not in WORLD_FIELDS:
                    raise ValueError(f"world: unknown field {f!r}")
                setattr(c.world, f, (C.c_double * 3)(*x) if f in ("ori_bias", "gyro_bias", "vel_bias") else x)
        else:
            setattr(c, k, v)
    return c


WORLD_FIELDS = [f for f, _ in World._fields_]


def draw_dict(draws):
    """Array of Draw -> dict of numpy arrays, one row per environment: scale, push, push_force (n, 2),
    push_onset, push_dur, push_phase, push_start, and world_<field> for each gait_world field."""
    out = {f: np.array([getattr(d, f) for d in draws]) for f in ("scale", "push", "push_onset", "push_dur",
                                                                  "push_phase", "push_start")}
    out["push_force"] = np.array([d.push_force[:] for d in draws])
    for f, t in World._fields_:
        vals = [getattr(d.world, f) for d in draws]
        # the field's own type: numpy would take a mix of seeds below and above 2^63 as float64
        arr = issubclass(t, C.Array)
        out["world_" + f] = np.array([v[:] for v in vals] if arr else vals, dtype=np.dtype(t._type_ if arr else t))
    return out


def _info_dtype():
    """EnvInfo's layout as a numpy structured dtype (fields at their C offsets)."""
    names, formats, offsets = [], [], []
    for f, t in EnvInfo._fields_:
        names.append(f)
        offsets.append(getattr(EnvInfo, f).offset)
        if issubclass(t, C.Array):
            formats.append((np.dtype(t._type_), (t._length_,)))
        else:
            formats.append(np.dtype(t))
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": C.sizeof(EnvInfo)})


_INFO_DTYPE = _info_dtype()


def info_dict(infos):
    """Array of EnvInfo -> dict of numpy arrays (one row per environment; integers as int64), copied
    out of the C structs through one structured view (getattr per field and environment cost a batch
    step ~0.1 ms)."""
    view = np.frombuffer(infos, dtype=_INFO_DTYPE)
    return {f: view[f].astype(np.int64) if view.dtype[f].kind == "i" else view[f].copy() for f in INFO_FIELDS}


class _Handle:
    """Owns a C environment handle; _FREE names the libgait function that releases it."""
    _FREE = None

    def close(self):
        if getattr(self, "h", None):
            getattr(self.L, self._FREE)(self.h)
            self.h = C.c_void_p()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


class Envs(_Handle):
    """A batch of n environments stepped in parallel in C, on `threads` threads (the config field; 0: one
    per CPU, at most n). Episodes restart by themselves."""
    _FREE = "gait_envs_free"

    def __init__(self, n=2, latent=2, lib=None, layout="paper", **cfg):
        self.L = load(lib)
        self.obs_dim = obs_dim(latent, layout)
        self.cfg = config(lib, latent_n=latent, layout=layout, **cfg)
        self.n, self.latent, self.layout = n, latent, layout
        self.h = C.c_void_p()
        err = C.create_string_buffer(600)
        rc = self.L.gait_envs_make(C.byref(self.cfg), n, C.byref(self.h), err, 600)
        if rc:
            raise RuntimeError(f"gait_envs_make: {self.L.gait_strerror(rc).decode()}: {err.value.decode()}")
        self.threads = self.L.gait_envs_threads(self.h)
        self._obs = np.zeros((n, self.obs_dim))
        self._fin = np.zeros((n, self.obs_dim))
        self._rew = np.zeros(n)
        self._done = np.zeros(n, dtype=np.int32)
        self._info = (EnvInfo * n)()
        self._act = np.zeros((n, 4))
        self._exp = np.zeros((n, 4))
        self.expert = self._exp.copy()
        # the arrays live as long as self: their pointers are made once, not per step
        self._step_args = (self.h, _dp(self._act), _dp(self._obs), _dp(self._exp), _dp(self._fin),
                           _dp(self._rew), self._done.ctypes.data_as(C.POINTER(C.c_int)), self._info)

    def reset(self, seed):
        rc = self.L.gait_envs_reset(self.h, C.c_uint64(int(seed)), _dp(self._obs), _dp(self._exp))
        if rc:
            raise RuntimeError(f"gait_envs_reset: {self.L.gait_strerror(rc).decode()}")
        self.expert = self._exp.copy()  # ALIP's action for each returned observation
        return self._obs.copy()

    def step(self, actions):
        self._act[:] = np.asarray(actions, dtype=np.float64).reshape(self.n, 4)
        rc = self.L.gait_envs_step(*self._step_args)
        if rc:
            raise RuntimeError(f"gait_envs_step: {self.L.gait_strerror(rc).decode()}")
        self.expert = self._exp.copy()
        return self._obs.copy(), self._rew.copy(), self._done.astype(bool), self._fin.copy(), info_dict(self._info)

    def priv(self):
        """(priv, final_priv), each (n, PRIV_DIM): the privileged state of the observations the last reset
        or step returned, and of that step's final_obs (a critic's input beside the observation)."""
        p, f = np.zeros((self.n, PRIV_DIM)), np.zeros((self.n, PRIV_DIM))
        if self.L.gait_envs_priv(self.h, _dp(p), _dp(f)):
            raise RuntimeError("gait_envs_priv failed")
        return p, f

    def set_rand_scale(self, s):
        """The randomisation curriculum's scale (0..1) for the episodes started from now on (stops the
        ramp of config rand.ramp_samples)."""
        if self.L.gait_envs_set_rand_scale(self.h, float(s)):
            raise ValueError(f"set_rand_scale: {s} is not in 0..1")

    def drawn(self):
        """(current, final): draw_dict of the episodes in progress, and of the episodes the last step
        ended (where done; else the one in progress)."""
        cur, fin = (Draw * self.n)(), (Draw * self.n)()
        if self.L.gait_envs_drawn(self.h, cur, fin):
            raise RuntimeError("gait_envs_drawn failed")
        return draw_dict(cur), draw_dict(fin)

    def set_vx_weights(self, w):
        """Weights of the VX_BINS equal bins of [vx_min, vx_max] for the commands drawn from now on
        (all 0: uniform)."""
        w = np.ascontiguousarray(w, dtype=np.float64)
        if w.shape != (VX_BINS,):
            raise ValueError(f"set_vx_weights takes {VX_BINS} weights")
        if self.L.gait_envs_set_vx_weights(self.h, _dp(w)):
            raise ValueError("set_vx_weights: weights must be finite and >= 0")



class Env(_Handle):
    """One environment with an explicit reset(seed, command) and set_command (evaluation)."""
    _FREE = "gait_env_free"

    def __init__(self, latent=2, lib=None, layout="paper", **cfg):
        self.L = load(lib)
        self.obs_dim = obs_dim(latent, layout)
        self.cfg = config(lib, latent_n=latent, layout=layout, **cfg)
        self.layout = layout
        self.h = C.c_void_p()
        err = C.create_string_buffer(600)
        rc = self.L.gait_env_make(C.byref(self.cfg), C.byref(self.h), err, 600)
        if rc:
            raise RuntimeError(f"gait_env_make: {self.L.gait_strerror(rc).decode()}: {err.value.decode()}")
        if self.L.gait_env_obs_dim(self.h) != self.obs_dim:
            raise RuntimeError(f"gait_env_make: observation of {self.L.gait_env_obs_dim(self.h)} values, "
                               f"train/env.py's layout {layout!r} has {self.obs_dim}")
        self._obs = np.zeros(self.obs_dim)
        self._info = EnvInfo()
        self._a = np.zeros(4)

    def _out(self):
        return self._obs.copy(), {f: np.array(getattr(self._info, f)) for f in INFO_FIELDS}

    def reset(self, seed, command=None):
        cmd = None if command is None else np.asarray(command, dtype=np.float64)
        rc = self.L.gait_env_reset(self.h, C.c_uint64(int(seed)), None if cmd is None else _dp(cmd),
                                   _dp(self._obs), C.byref(self._info))
        if rc:
            raise RuntimeError(f"gait_env_reset: {self.L.gait_strerror(rc).decode()}")
        return self._out()

    def step(self, action):
        self._a[:] = action
        rc = self.L.gait_env_step(self.h, _dp(self._a), _dp(self._obs), C.byref(self._info))
        if rc:
            raise RuntimeError(f"gait_env_step: {self.L.gait_strerror(rc).decode()}")
        return self._out()

    def set_command(self, command):
        c = np.asarray(command, dtype=np.float64)
        self.L.gait_env_set_command(self.h, _dp(c))

    def drawn(self):
        """draw_dict (one row) of the episode in progress."""
        d = Draw()
        self.L.gait_env_drawn(self.h, C.byref(d))
        return {k: v[0] for k, v in draw_dict([d]).items()}

    def set_rand_scale(self, s):
        if self.L.gait_env_set_rand_scale(self.h, float(s)):
            raise ValueError(f"set_rand_scale: {s} is not in 0..1")

    def priv(self):
        """The privileged state (PRIV_DIM) of the last observation returned."""
        p = np.zeros(PRIV_DIM)
        self.L.gait_env_priv(self.h, _dp(p))
        return p

