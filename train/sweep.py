"""Independent commands (gaitctl sim runs of an evaluation or a robustness sweep) and independent Python
calls (a screen's snapshots) here or as Ray tasks.

    from train import sweep
    sweep.connect(args.ray)                 # None: here (subprocesses); an address or "local": Ray
    p = sweep.popen(cmd, stdout=of, outputs=[log], inputs=[profile])
    ... p.poll(), p.returncode, p.kill(), p.wait()   # as subprocess.Popen(cmd, stdout=of, stderr=STDOUT)
    ref = sweep.task(fn).remote(*args)       # connected: fn(*args) as a one-CPU Ray task; sweep.get(refs)

popen() returns a subprocess.Popen when not connected, so a caller's scheduling loop (start `--jobs` at a
time, poll, read what each wrote) stays as it is. Connected, each command is a Ray task (one CPU) run in
the node's copy of the repository: paths inside the repository in the command are sent relative to it;
the files named in `inputs` (profiles the caller wrote) travel with the task and are written on the node
where they are missing or differ; the command's output and the files named in `outputs` come back and
are written where the caller asked (the same bytes, on a shared path too). The task refuses to run a
command whose program differs from the caller's (sha256: a node must run the caller's build; gaitctl
holds the controller and its weights). A command is a function of its arguments (its seed among them),
so a sweep's results file is the same wherever its runs ran. The build reaches the nodes as for PPO
(docs/TRAINING.md, "On a cluster": a shared path, or --ray-ship's working_dir).

A task runs its command with subprocess.run, its output into a pipe it reads to the end; it starts no
pool and no Ray of its own, so a task holds its one CPU and nothing waits on another task.
"""
import os
import socket
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
_ray = None
_owned = False


class BuildMismatch(RuntimeError):
    """A node's program differs from the caller's."""


def connect(address, ship=False):
    """Run popen()'s commands on the Ray cluster at address ("local": a new instance here, a CPU per core,
    its dashboard off); None: here again (and the connection this module made is closed). A process
    already connected (a ray.init of its own) keeps its connection. Raises (Ray's own errors,
    ConnectionError) when it cannot connect."""
    global _ray, _owned
    RayProc._task = None
    if _ray is not None and _owned:
        _ray.shutdown()
    _ray, _owned = None, False
    if address is None:
        return
    _reachable(address)
    from train.ppo.ray_sampler import init_ray
    _ray, _owned = init_ray(address, cpus=os.cpu_count() if address == "local" else None, ship=ship)


def _reachable(address):
    """ConnectionError when nothing accepts a connection at a host:port address: Ray itself retries for
    many minutes."""
    host, sep, port = address.rpartition(":")
    if address in ("local", "auto") or "://" in address or not sep or not port.isdigit():
        return  # Ray's own checks (and its message for a malformed address)
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as e:
        raise ConnectionError(f"nothing accepts connections at {address} ({e.strerror or e}): "
                              "is a Ray head running there?") from None


def connected():
    return _ray is not None


def _rel(x):
    s = str(x)
    root = str(REPO) + os.sep
    return s[len(root):] if s.startswith(root) else s


_shas = {}


def _sha(path):
    """sha256 of a file, once per version of it (a sweep starts hundreds of runs of one program)."""
    from train.ppo.ray_sampler import file_sha
    try:
        st = os.stat(path)
    except OSError:
        return None
    key = (str(path), st.st_mtime_ns, st.st_size)
    if key not in _shas:
        _shas[key] = file_sha(path)
    return _shas[key]


def _run(cmd, outputs, inputs, want):
    """A Ray task: cmd in this node's repository; (returncode, output, each output's bytes or None,
    refusal or None). inputs: (path, bytes) written first where missing or different; want: the caller's
    sha256 of cmd[0]."""
    top = Path(__file__).resolve().parent.parent
    exe = top / cmd[0]
    have = _sha(exe)
    if have != want:
        has = f"has sha256 {have[:12]}" if have else "is missing"
        return None, b"", [], (f"on {socket.gethostname()}: {exe} {has}, the caller's sha256 {want[:12]}: "
                               "every node must run the caller's build (docs/TRAINING.md, On a cluster)")
    for name, data in inputs:
        p = top / name
        if not (p.is_file() and p.read_bytes() == data):
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(data)
    for o in outputs:  # a log's directory may exist only on the caller's node
        (top / o).parent.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(cmd, cwd=top, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    return r.returncode, r.stdout, [(top / o).read_bytes() if (top / o).is_file() else None for o in outputs], None


class RayProc:
    """subprocess.Popen's poll / wait / kill / returncode for a command run as a Ray task. poll() and wait()
    raise BuildMismatch when the node's program is not the caller's."""

    _task = None

    def __init__(self, cmd, stdout, outputs, inputs):
        self.out, self.outputs = stdout, [str(o) for o in outputs]
        if RayProc._task is None:
            RayProc._task = _ray.remote(num_cpus=1)(_run)
        exe = Path(cmd[0]) if os.path.isabs(str(cmd[0])) else REPO / str(cmd[0])
        sent = [(_rel(i), Path(i).read_bytes()) for i in inputs]
        self.ref = RayProc._task.remote([_rel(c) for c in cmd], [_rel(o) for o in self.outputs], sent, _sha(exe))
        self.returncode = None

    def _collect(self):
        rc, text, files, refusal = _ray.get(self.ref)
        if refusal:
            self.returncode = -1
            raise BuildMismatch(refusal)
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
            except BuildMismatch:
                raise
            except Exception:  # cancelled by kill()
                self.returncode = -9
        return self.returncode

    def kill(self):
        if self.returncode is None:
            _ray.cancel(self.ref, force=True)


def popen(cmd, stdout=None, outputs=(), cwd=None, inputs=()):
    """subprocess.Popen(cmd, stdout=stdout, stderr=STDOUT, cwd=cwd) here, or a RayProc when connected.
    stdout: a text file open for writing (the command's output and errors); outputs: files the command
    writes that the caller reads afterwards; inputs: files it reads that a node may lack (sent with the
    task). With Ray, relative paths are the repository's (cwd must be the repository or None)."""
    if _ray is None:
        return subprocess.Popen([str(c) for c in cmd], stdout=stdout, stderr=subprocess.STDOUT, cwd=cwd)
    if cwd is not None and Path(cwd).resolve() != REPO:
        raise ValueError("sweep.popen on Ray: commands run in the repository (cwd must be it)")
    return RayProc(cmd, stdout, outputs, inputs)


def task(fn):
    """fn as a one-CPU Ray task (connected only): task(fn).remote(*args) -> a reference for get()."""
    if _ray is None:
        raise RuntimeError("sweep.task: not connected (sweep.connect first)")
    return _ray.remote(num_cpus=1)(fn)


def get(refs):
    return _ray.get(refs)
