"""Independent commands (gaitctl sim runs of an evaluation or a robustness sweep) here or as Ray tasks.

    from train import sweep
    sweep.connect(args.ray)                 # None: here (subprocesses); an address or "local": Ray
    p = sweep.popen(cmd, stdout=of, outputs=[log])   # as subprocess.Popen(cmd, stdout=of, stderr=STDOUT)
    ... p.poll(), p.returncode, p.kill(), p.wait()

popen() returns a subprocess.Popen when not connected, so a caller's scheduling loop (start `--jobs` at a
time, poll, read what each wrote) stays as it is. Connected, each command is a Ray task (one CPU) run in
the node's copy of the repository: paths inside the repository in the command are sent relative to it,
the command's output and the files named in `outputs` come back and are written where the caller
asked (the same bytes, on a shared path too). A command is a function of its arguments (its seed
among them), so a sweep's results file is the same wherever its runs ran. The build reaches the nodes
as for PPO (docs/TRAINING.md, "On a cluster": a shared path, or --ray-ship's working_dir).
"""
import os
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
_ray = None


def connect(address, ship=False):
    """Run popen()'s commands on the Ray cluster at address ("local": a new instance here); None: here."""
    global _ray
    if address is None:
        _ray = None
        return
    from train.ppo.ray_sampler import init_ray
    _ray = init_ray(address, cpus=os.cpu_count() if address == "local" else None, ship=ship)[0]


def _rel(x):
    s = str(x)
    root = str(REPO) + os.sep
    return s[len(root):] if s.startswith(root) else s


def _run(cmd, outputs):
    """A Ray task: cmd in this node's repository; (returncode, output, each output's bytes or None)."""
    top = Path(__file__).resolve().parent.parent
    for o in outputs:  # a log's directory may exist only on the caller's node
        (top / o).parent.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(cmd, cwd=top, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    return r.returncode, r.stdout, [(top / o).read_bytes() if (top / o).is_file() else None for o in outputs]


class RayProc:
    """subprocess.Popen's poll / wait / kill / returncode for a command run as a Ray task."""

    def __init__(self, cmd, stdout, outputs):
        self.out, self.outputs = stdout, [str(o) for o in outputs]
        task = _ray.remote(num_cpus=1)(_run)
        self.ref = task.remote([_rel(c) for c in cmd], [_rel(o) for o in self.outputs])
        self.returncode = None

    def _collect(self):
        rc, text, files = _ray.get(self.ref)
        if self.out is not None:
            self.out.write(text.decode(errors="replace"))
            self.out.flush()
        for o, data in zip(self.outputs, files):
            if data is not None:
                p = Path(o) if os.path.isabs(o) else REPO / o
                if not (p.is_file() and p.read_bytes() == data):  # on a shared path it is there already
                    p.parent.mkdir(parents=True, exist_ok=True)
                    p.write_bytes(data)
        self.returncode = rc

    def poll(self):
        if self.returncode is None:
            done, _ = _ray.wait([self.ref], timeout=0)
            if done:
                self._collect()
        return self.returncode

    def wait(self):
        if self.returncode is None:
            try:
                self._collect()
            except Exception:
                self.returncode = -9
        return self.returncode

    def kill(self):
        if self.returncode is None:
            _ray.cancel(self.ref, force=True)


def popen(cmd, stdout=None, outputs=(), cwd=None):
    """subprocess.Popen(cmd, stdout=stdout, stderr=STDOUT, cwd=cwd) here, or a RayProc when connected.
    stdout: a text file open for writing (the command's output and errors); outputs: files the command
    writes that the caller reads afterwards. With Ray, relative paths are the repository's (cwd must be
    the repository or None)."""
    if _ray is None:
        return subprocess.Popen([str(c) for c in cmd], stdout=stdout, stderr=subprocess.STDOUT, cwd=cwd)
    if cwd is not None and Path(cwd).resolve() != REPO:
        raise ValueError("sweep.popen on Ray: commands run in the repository (cwd must be it)")
    return RayProc(cmd, stdout, outputs)

