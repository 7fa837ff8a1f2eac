"""python -m train.recipe RECIPE.toml: one policy from nothing to its weight headers, by its recipe.

    python -m train.recipe train/recipes/n2.toml --seed 0        (make policy N=2 SEED=0)

A recipe (train/recipes/nN.toml) names every stage and its options; the stages it has run in order:
  collect   python -m train collect: the ALIP dataset                          -> OUT/dataset.npz
  ae        python -m train ae: the autoencoder on it                          -> OUT/ae/model.pt
  lib       its encoder and decoder exported (OUT/weights/, the other headers weights/'s) and a private
            libgait.so built with them (OUT/lib/): the environment's z is this encoder's
  imitate   python -m train imitate: DAgger imitation of ALIP                  -> OUT/imitate/
  refit     python -m train imitate --refit: a fresh fit on its aggregate      -> OUT/refit/model.pt
  ppo       python -m train ppo, one [[ppo]] phase after the other in one run folder (OUT/ppo/): phase k
            runs until the run holds `until` samples, with [ppo_all]'s options and then its own (--resume
            keeps the reward's and the environment's options and records each change in the metadata);
            `init = "refit"` starts the first from the refit; a [rand] table (and a phase's own `rand`
            table over it) is passed as --rand: per-episode pushes and worlds (docs/TRAINING.md)
  screen    python -m train.screen over the snapshots (and the listed candidates): the pick rule
  export    the pick exported with the recipe's text and sha256 in the header (RECIPE, RECIPE_SHA256),
            then the encoder, decoder and policy headers (and their test vectors) copied to --weights-out
The runner passes --seed, the data and checkpoint paths and --lib itself (a recipe that gives them is
refused). In args, {seed}, {out} and {recipe_dir} are replaced.

A fine-tune (train/recipes/n2_turn.toml): a top-level `init = "weights/policy_n2.h"` (a policy header or
checkpoint, relative to the repository) starts the first [[ppo]] phase from that policy. There is then no
collect, ae, imitate or refit: the environment is the build's own (its encoder is weights/'s, which the
policy must have been trained on), so `lib` builds nothing. The export takes the [screen]'s pick (the
PPO run's last policy, OUT/ppo/last.pt, without one) and copies only the policy header (and its test
vectors).

Where PPO samples: a [ray] table (address = "local" or the head's host:port, workers = K, and optionally
worker_cpus = C, ship = true) runs every phase's rollouts on Ray (python -m train ppo --ray ...) and the
screen's simulations as Ray tasks (python -m train.screen --ray ADDRESS); --ray ADDRESS and --workers K
on this command give or replace it. The batch is the same wherever it is
sampled, so [ray] is no part of the stages' hashes: a run started on one machine may go on on a cluster.

Stopping and resuming: OUT/recipe_state.json records each finished stage with a hash of its options
and of everything before it. A rerun skips the finished stages (and refuses when a finished stage's
options have changed: that is another recipe, give another --out), restarts a stage that was stopped
before it finished (collect, ae, imitate, refit, screen: each is a function of its seed, so the restart
gives what an uninterrupted run would), and goes on with a stopped PPO phase from the run's state.pt
(the last finished iteration; a phase's --critic-warmup counts the iterations it already ran). A recipe
may grow: [[ppo]] phases appended after the ones a finished run holds make the run go on with them from
its state.pt, then screen and export again.
"""
import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
STAGES = ("collect", "ae", "lib", "imitate", "refit", "ppo", "screen", "export")
OWN = {"--seed", "--out", "--data", "--lib", "--weights", "--refit", "--init", "--resume", "--latent", "--csv",
       "--max-samples", "--gaitctl", "--recipe"}

# the [ray] table's keys and types, and the ppo options it stands for
RAY_KEYS = {"address": str, "workers": int, "worker_cpus": int, "ship": bool}
RAY_ARGS = {"--ray", "--workers", "--worker-cpus", "--ray-ship"}


class RecipeError(Exception):
    pass


def parse(argv):
    p = argparse.ArgumentParser(prog="python -m train.recipe", description=__doc__.splitlines()[0])
    p.add_argument("recipe", help="the recipe (train/recipes/nN.toml)")
    p.add_argument("--seed", type=int, default=None, help="the seed of every stage (default: the recipe's seed)")
    p.add_argument("--out", default=None, help="run folder (default train/runs/recipe_nN_sSEED)")
    p.add_argument("--weights-out", default=str(REPO / "weights"),
                   help="where the finished headers go (default weights/)")
    p.add_argument("--build", default=os.environ.get("GAIT_BUILD", str(REPO / "build")),
                   help="the build whose objects the private libgait.so is linked from (default $GAIT_BUILD or build/)")
    p.add_argument("--stop-after", default=None, metavar="STAGE",
                   help="stop once this stage is finished (ppo.K: after the K-th PPO phase)")
    p.add_argument("--dry-run", action="store_true", help="print the stages' commands, run nothing")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="sample PPO's rollouts on this Ray cluster (local: a new instance here): the recipe's [ray] address")
    p.add_argument("--workers", type=int, default=None, metavar="K", help="Ray sampler actors: the recipe's [ray] workers")
    return p.parse_args(argv)


def sha(text):
    return hashlib.sha256(text.encode()).hexdigest()


def load(path):
    text = Path(path).read_text(encoding="utf-8")
    try:
        r = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise RecipeError(f"{path}: {e}")
    if r.get("latent") not in (2, 4, 8):
        raise RecipeError(f"{path}: latent must be 2, 4 or 8")
    unknown = set(r) - {"latent", "seed", "collect", "ae", "imitate", "refit", "ppo_all", "ppo", "screen", "export",
                        "rand", "ray", "init"}
    if unknown:
        raise RecipeError(f"{path}: unknown keys {sorted(unknown)}")
    ray = r.get("ray", {})
    bad = set(ray) - set(RAY_KEYS)
    if bad or not all(isinstance(ray[k], t) and (t is not int or ray[k] >= 1) for k, t in RAY_KEYS.items() if k in ray):
        raise RecipeError(f"{path}: [ray] takes address (a string), workers and worker_cpus (integers >= 1) and "
                          f"ship (true/false)")
    if "init" in r:
        if not isinstance(r["init"], str) or not r.get("ppo"):
            raise RecipeError(f"{path}: init names the policy (a path) the [[ppo]] phases fine-tune")
        for st in ("collect", "ae", "imitate", "refit"):
            if st in r:
                raise RecipeError(f"{path}: [{st}] with init: a fine-tune starts from the policy and weights/'s encoder")
    for need in () if "init" in r else ("collect", "ae", "screen"):
        if need not in r:
            raise RecipeError(f"{path}: no [{need}] stage")
    if not r.get("ppo") and "refit" not in r:
        raise RecipeError(f"{path}: neither [[ppo]] phases nor a [refit] to deploy")
    for st in ("collect", "ae", "imitate", "refit", "ppo_all", "screen", "export"):
        for a in r.get(st, {}).get("args", []):
            if a.split("=")[0] in RAY_ARGS:
                raise RecipeError(f"{path}: [{st}] gives {a}: where PPO samples is the [ray] table")
            if a.split("=")[0] in OWN:
                raise RecipeError(f"{path}: [{st}] gives {a}: the runner sets it")
    last = 0
    for k, ph in enumerate(r.get("ppo", [])):
        if not isinstance(ph.get("until"), int) or ph["until"] <= last:
            raise RecipeError(f"{path}: [[ppo]] phase {k + 1}: `until` (samples) must be an integer above the "
                              f"previous phase's")
        last = ph["until"]
        for a in ph.get("args", []):
            if a.split("=")[0] in OWN | RAY_ARGS:
                raise RecipeError(f"{path}: [[ppo]] phase {k + 1} gives {a}: the runner sets it")
        if ph.get("init") not in (None, "refit") or (ph.get("init") and (k or "refit" not in r)):
            raise RecipeError(f"{path}: [[ppo]] init = \"refit\" is for the first phase, with a [refit] stage")
    return text, r


class Runner:
    def __init__(self, a):
        self.a = a
        self.path = Path(a.recipe).resolve()
        self.text, self.r = load(self.path)
        self.N = self.r["latent"]
        self.seed = a.seed if a.seed is not None else int(self.r.get("seed", 0))
        # a fine-tune's folder is named by its recipe (recipe_n2_turn_s0), beside the from-nothing recipe_nN_sS
        stem = self.path.stem if self.r.get("init") else f"n{self.N}"
        self.out = Path(a.out or REPO / "train" / "runs" / f"recipe_{stem}_s{self.seed}").resolve()
        self.core_lib = self.out / "lib" / "libgait.so"  # rebuilt with this run's encoder
        self.lib = self.out / "lib" / "libgait_env.so"  # what the environment loads; finds the core beside it
        self.weights = self.out / "weights"
        self.init = self.r.get("init")
        if self.init:  # a fine-tune: the build's environment, weights/'s encoder
            self.lib = Path(a.build).resolve() / "libgait_env.so"
            self.weights = REPO / "weights"
        self.state_path = self.out / "recipe_state.json"
        self.py = sys.executable

    # --- bookkeeping -----------------------------------------------------------------------------
    def sub(self, args):
        return [str(x).replace("{seed}", str(self.seed)).replace("{out}", str(self.out))
                .replace("{recipe_dir}", str(self.path.parent)) for x in args]

    def hashes(self):
        """Each stage's hash: its options, the seed and latent size, and the hash before it."""
        h = sha(json.dumps({"latent": self.N, "seed": self.seed, **({"init": self.init} if self.init else {})}))
        out = {}
        for st in self.stages():
            cfg = self.r.get(st) if st != "lib" else {"build": "lib"}
            if st == "ppo":
                cfg = {"all": self.r.get("ppo_all"), "phases": cfg}
            h = sha(h + json.dumps(cfg, sort_keys=True))
            out[st] = h
        return out

    def ray_args(self):
        """The ppo options of the [ray] table, with this command's --ray and --workers over it."""
        ray = dict(self.r.get("ray", {}))
        if self.a.ray is not None:
            ray["address"] = self.a.ray
        if self.a.workers is not None:
            ray["workers"] = self.a.workers
        if "address" not in ray:
            if len(ray):
                raise RecipeError(f"recipe: {self.path}: [ray] (or --workers) without an address (--ray)")
            return []
        out = ["--ray", ray["address"], "--workers", ray.get("workers", 1)]
        if "worker_cpus" in ray:
            out += ["--worker-cpus", ray["worker_cpus"]]
        return out + (["--ray-ship"] if ray.get("ship") else [])

    def stages(self):
        return [s for s in STAGES if s in ("lib", "export") or self.r.get(s)]

    def read_state(self):
        return json.loads(self.state_path.read_text()) if self.state_path.exists() else {"stages": {}}

    def write_state(self, st):
        tmp = self.state_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(st, indent=1))
        os.replace(tmp, self.state_path)

    def run(self, cmd, **kw):
        print("recipe: " + " ".join(str(c) for c in cmd), flush=True)
        if self.a.dry_run:
            return
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
        rc = subprocess.call([str(c) for c in cmd], cwd=REPO, env=env, **kw)
        if rc:
            raise RecipeError(f"the stage's command exited {rc}: {' '.join(str(c) for c in cmd)}")

    # --- stages ----------------------------------------------------------------------------------
    def collect(self):
        gaitctl = Path(self.a.build) / "gaitctl"
        self.run([self.py, "-m", "train", "collect", "--gaitctl", gaitctl, "--out", self.out / "dataset.npz",
                  "--seed", self.seed, "--force", *self.sub(self.r["collect"].get("args", []))])

    def ae(self):
        self.run([self.py, "-m", "train", "ae", "--latent", self.N, "--data", self.out / "dataset.npz", "--out",
                  self.out / "ae", "--seed", self.seed, "--force", *self.sub(self.r["ae"].get("args", []))])

    def build_lib(self):
        if self.init:
            print(f"recipe: a fine-tune of {self.init}: the environment is {self.lib}, the encoder weights/'s")
            return
        self.build_private_lib()

    def build_private_lib(self):
        """OUT/weights: weights/'s headers with this run's encoder and decoder; OUT/lib/libgait.so linked from
        the build's objects with weights.o compiled against OUT/weights (the Makefile's own commands), beside
        copies of the build's libgait_sim.so and libgait_env.so, which load the libgait.so beside them."""
        if self.a.dry_run:
            print(f"recipe: export {self.out / 'ae' / 'model.pt'} into {self.weights}; build {self.lib}")
            return
        shutil.rmtree(self.weights, ignore_errors=True)
        (self.weights / "vectors").mkdir(parents=True)
        for f in (REPO / "weights").glob("*.h"):
            shutil.copy(f, self.weights / f.name)
        for f in (REPO / "weights" / "vectors").glob("*.h"):
            shutil.copy(f, self.weights / "vectors" / f.name)
        self.run([self.py, "-m", "train", "export", self.out / "ae" / "model.pt", "--out", self.weights,
                  "--recipe", self.out / "recipe.toml", "--quiet"])
        build = Path(self.a.build).resolve()
        b = os.path.relpath(build, REPO)
        obj = f"{b}/obj/libgait/src/weights.o"

        def make_cmd(target, pick):
            r = subprocess.run(["make", "-s", "-n", f"BUILD={b}", "-W", "libgait/src/weights.c", target], cwd=REPO,
                               capture_output=True, text=True)
            lines = [ln for ln in r.stdout.splitlines() if pick(ln)]
            if r.returncode or len(lines) != 1:
                raise RecipeError(f"recipe: cannot find the Makefile's command for {target} (make -n): {r.stderr[-300:]}")
            return lines[0]
        cc = make_cmd(obj, lambda ln: "-c libgait/src/weights.c" in ln)
        ld = make_cmd(f"{b}/libgait.so", lambda ln: f"-o {b}/libgait.so " in ln + " ")
        (self.out / "lib").mkdir(parents=True, exist_ok=True)
        own_obj = self.out / "lib" / "weights.o"
        cc = cc.replace("-Iweights", f"-I{self.weights}").replace(f"-o {obj}", f"-o {own_obj}").replace("-MMD -MP", "")
        ld = ld.replace(f"-o {b}/libgait.so", f"-o {self.core_lib}.tmp").replace(obj, str(own_obj))
        for c in (cc, ld):
            print("recipe: " + c[:160] + " ...", flush=True)
            if subprocess.call(c, shell=True, cwd=REPO):
                raise RecipeError("recipe: building the private libgait.so failed")
        os.replace(f"{self.core_lib}.tmp", self.core_lib)
        for so in ("libgait_sim.so", "libgait_env.so"):
            shutil.copy(build / so, self.out / "lib" / (so + ".tmp"))
            os.replace(self.out / "lib" / (so + ".tmp"), self.out / "lib" / so)

    def imitate(self):
        shutil.rmtree(self.out / "imitate", ignore_errors=True)
        self.run([self.py, "-m", "train", "imitate", "--latent", self.N, "--lib", self.lib, "--weights", self.weights,
                  "--out", self.out / "imitate", "--seed", self.seed, *self.sub(self.r["imitate"].get("args", []))])

    def refit(self):
        data = self.out / "imitate" / "data.npz"
        self.run([self.py, "-m", "train", "imitate", "--latent", self.N, "--refit", data, "--lib", self.lib,
                  "--weights", self.weights, "--out", self.out / "refit", "--seed", self.seed,
                  *self.sub(self.r["refit"].get("args", []))])

    def ppo_progress(self):
        """(samples, iterations) of the PPO run so far."""
        sp = self.out / "ppo" / "state.pt"
        if not sp.exists():
            return 0, 0
        import torch
        st = torch.load(sp, map_location="cpu", weights_only=False)
        return int(st["samples"]), int(st["iter"])

    def phase_hash(self, k):
        return sha(self.hashes()["lib"] + json.dumps({"all": self.r.get("ppo_all"), "phases": self.r["ppo"][:k + 1],
                                                      **({"rand": self.r["rand"]} if "rand" in self.r else {})},
                                                     sort_keys=True))

    def ppo_phase(self, k, ph, state):
        done = state.setdefault("ppo_phases_done", {})
        if str(k) in done:
            if done[str(k)] != self.phase_hash(k):
                raise RecipeError(f"recipe: {self.out}: PPO phase {k + 1} was run with other options: give another --out")
            return
        samples, it = self.ppo_progress()
        starts = state.setdefault("ppo_phase_start_iter", {})
        starts.setdefault(str(k), it)
        if not self.a.dry_run:
            self.write_state(state)
        args = self.sub(self.r.get("ppo_all", {}).get("args", []) + ph.get("args", []))
        rand = {**self.r.get("rand", {}), **ph.get("rand", {})}  # [rand], then the phase's own rand table
        if rand:
            args += ["--rand", json.dumps(rand, sort_keys=True)]
        done_here = it - starts[str(k)]
        for i, x in enumerate(args):  # a resumed phase does not warm its critic up again
            if x == "--critic-warmup":
                args[i + 1] = str(max(0, int(args[i + 1]) - done_here))
        cmd = [self.py, "-m", "train", "ppo", "--latent", self.N, "--lib", self.lib, "--weights", self.weights,
               "--out", self.out / "ppo", "--seed", self.seed, "--max-samples", ph["until"], *args, *self.ray_args()]
        if k or (self.out / "ppo" / "state.pt").exists():
            cmd.append("--resume")
        elif ph.get("init") == "refit":
            cmd += ["--init", self.out / "refit" / "model.pt"]
        elif self.init:
            cmd += ["--init", REPO / self.sub([self.init])[0]]
        if sys.stderr.isatty():
            cmd.append("--progress")
        self.run(cmd)
        if self.a.dry_run:
            return
        if self.ppo_progress()[0] < ph["until"]:
            raise RecipeError(f"recipe: PPO phase {k + 1} stopped before {ph['until']} samples (rerun to go on)")
        done[str(k)] = self.phase_hash(k)
        self.write_state(state)

    def screen(self):
        sc = self.r["screen"]
        cands = []
        if self.r.get("ppo"):
            cands.append(self.out / "ppo")
        for c in sc.get("candidates", []):
            cands.append({"refit": self.out / "refit" / "model.pt"}.get(c) or Path(self.sub([c])[0]))
        ray = self.ray_args()  # the screen's simulations go where PPO sampled (the same rows and pick)
        self.run([self.py, "-m", "train.screen", *cands, "--lib", self.lib, "--csv", self.out / "screen.csv",
                  *self.sub(sc.get("args", [])), *(ray[:2] if ray else [])])
        if self.a.dry_run:
            return None
        from train.screen import pick, read_rows
        best = pick(read_rows(self.out / "screen.csv"))
        if best is None:
            raise RecipeError("recipe: no snapshot passed the screen's gate: nothing to deploy")
        return best["name"]

    def export(self, state):
        if self.init:
            return self.export_policy(state)
        pick = "PICK" if self.a.dry_run else state["stages"]["screen"]["pick"]
        final = self.out / "final"
        shutil.rmtree(final, ignore_errors=True)
        # the encoder and decoder again (the same tensors the library was built with), now with the whole recipe
        self.run([self.py, "-m", "train", "export", self.out / "ae" / "model.pt", pick, "--out", final,
                  "--recipe", self.out / "recipe.toml"])
        if self.a.dry_run:
            return
        dst = Path(self.a.weights_out)
        (dst / "vectors").mkdir(parents=True, exist_ok=True)
        n = self.N
        for kind in ("encoder", "decoder"):
            if _tensor_sha(final / f"{kind}_n{n}.h") != _tensor_sha(self.weights / f"{kind}_n{n}.h"):
                raise RecipeError(f"recipe: {kind}_n{n}: the re-export differs from the library's")
        # the policy is policy_nN.h, or policy_nN_<layout>.h in another input layout (train/export.py)
        pol = [p.name for p in sorted(final.glob(f"policy_n{n}*.h"))]
        if len(pol) != 1:
            raise RecipeError(f"recipe: {final}: {len(pol)} policy headers, not one")
        files = [(final / f"{k}_n{n}.h", f"{k}_n{n}.h") for k in ("encoder", "decoder")] + [(final / pol[0], pol[0])]
        for src, name in files:
            shutil.copy(src, dst / name)
            shutil.copy(src.parent / "vectors" / name, dst / "vectors" / name)
        print(f"recipe: {', '.join(name for _, name in files)} -> {dst} (policy: {pick})")

    def export_policy(self, state):
        """A fine-tune's export: its policy (the screen's pick when the recipe has a [screen], else the run's
        last) with the recipe; the policy header alone goes to --weights-out."""
        final = self.out / "final"
        shutil.rmtree(final, ignore_errors=True)
        if not self.r.get("screen"):
            pick = self.out / "ppo" / "last.pt"
        else:
            pick = "PICK" if self.a.dry_run else state["stages"]["screen"]["pick"]
        self.run([self.py, "-m", "train", "export", pick, "--out", final, "--recipe", self.out / "recipe.toml"])
        if self.a.dry_run:
            return
        dst = Path(self.a.weights_out)
        (dst / "vectors").mkdir(parents=True, exist_ok=True)
        for h in final.glob("policy_*.h"):
            shutil.copy(h, dst / h.name)
            shutil.copy(final / "vectors" / h.name, dst / "vectors" / h.name)
            print(f"recipe: {h.name} -> {dst} (policy: {pick})")

    def grow_ppo(self, state, hashes):
        """A finished run whose recipe has gained [[ppo]] phases after the ones it ran (each of those with
        the same options and everything before it the same) goes on: the ppo stage and the stages after
        it are no longer done, and the new phases resume the run where its last phase ended."""
        rec = state["stages"].get("ppo", {})
        done = state.get("ppo_phases_done", {})
        if not rec.get("done") or rec["hash"] == hashes.get("ppo") or not done:
            return
        phases = self.r.get("ppo", [])
        # a phase's hash chains everything before it; a changed imitate or refit go() refuses on its own hash
        if len(phases) <= len(done) or any(done.get(str(k)) != self.phase_hash(k) for k in range(len(done))):
            return  # not the same phases with more after them: go() refuses
        print(f"recipe: the recipe has {len(phases) - len(done)} PPO phase(s) after the {len(done)} this run "
              f"finished: the run goes on from them", flush=True)
        for st in STAGES[STAGES.index("ppo"):]:
            state["stages"].pop(st, None)
        if not self.a.dry_run:
            self.write_state(state)

    # --- the whole run ---------------------------------------------------------------------------
    def go(self):
        self.out.mkdir(parents=True, exist_ok=True)
        hashes = self.hashes()
        state = self.read_state()
        self.grow_ppo(state, hashes)
        for st, rec in state["stages"].items():
            if rec.get("done") and st in hashes and rec["hash"] != hashes[st]:
                raise RecipeError(f"recipe: {self.out}: stage {st} was run with other options or an earlier stage's "
                                  f"(another recipe or seed): give another --out")
        if not self.a.dry_run:
            (self.out / "recipe.toml").write_text(self.text, encoding="utf-8")
            state.update(recipe=str(self.path), recipe_sha256=sha(self.text), seed=self.seed)
            self.write_state(state)
        stop = self.a.stop_after
        t0 = time.time()
        for st in self.stages():
            rec = state["stages"].get(st, {})
            if rec.get("done"):
                print(f"recipe: {st}: done (skipped)", flush=True)
                if stop == st:
                    return 0
                continue
            print(f"recipe: {st} ...", flush=True)
            t = time.time()
            extra = {}
            if st == "collect":
                self.collect()
            elif st == "ae":
                self.ae()
            elif st == "lib":
                self.build_lib()
            elif st == "imitate":
                self.imitate()
            elif st == "refit":
                self.refit()
            elif st == "ppo":
                for k, ph in enumerate(self.r["ppo"]):
                    self.ppo_phase(k, ph, state)
                    if stop == f"ppo.{k + 1}":
                        print(f"recipe: stopped after PPO phase {k + 1}")
                        return 0
            elif st == "screen":
                extra["pick"] = self.screen()
            elif st == "export":
                self.export(state)
            if self.a.dry_run:
                continue
            state["stages"][st] = {"done": True, "hash": hashes[st], "wall_s": round(time.time() - t, 1), **extra}
            self.write_state(state)
            if stop == st:
                print(f"recipe: stopped after {st}")
                return 0
        print(f"recipe: finished in {time.time() - t0:.0f} s ({self.out})")
        return 0


def _tensor_sha(path):
    m = re.search(r'^#define GAIT_W_\w+_SHA256 "([0-9a-f]{64})"', Path(path).read_text(), flags=re.M)
    return m.group(1) if m else None


def main(argv=None):
    a = parse(argv)
    if a.workers is not None and a.workers < 1:
        print("recipe: --workers takes K >= 1", file=sys.stderr)
        return 2
    if a.stop_after and not re.fullmatch(r"(collect|ae|lib|imitate|refit|screen|export|ppo(\.\d+)?)", a.stop_after):
        print(f"recipe: --stop-after {a.stop_after}: not a stage", file=sys.stderr)
        return 2
    try:
        if not Path(a.recipe).exists():
            raise RecipeError(f"recipe: {a.recipe} not found")
        return Runner(a).go()
    except RecipeError as e:
        msg = str(e)
        print(msg if msg.startswith("recipe:") else f"recipe: {msg}", file=sys.stderr)
        return 2 if "not found" in msg or "give another --out" in msg or ".toml:" in msg else 1


if __name__ == "__main__":
    sys.exit(main())
