"""``grader doctor``: is this the environment the course was built for, and if not, what differs.

A student whose numbers disagree with the notebook's, or whose public check fails with an
``AttributeError`` from gymnasium, most often has other versions installed than the ones the
course pins. The doctor checks, in a few seconds:

* **versions**: Python and torch, numpy, gymnasium, mujoco against ``pyproject.toml``'s pins
  (the one place where versions are pinned), and that torch is a CPU build;
* **rollouts**: a fixed-seed rollout of CartPole-v1, Pendulum-v1 and HalfCheetah-v5
  (``course.envs.make_env``, fixed actions, :data:`STEPS` observations rounded to
  :data:`DECIMALS` decimals, hashed) against the fingerprint recorded in
  ``grader/fingerprints.json`` by ``grader doctor --record``. Same versions and another hash
  means floating-point differences of this CPU; other versions, most likely the versions;
* **rendering**: MuJoCo offscreen rendering (``MUJOCO_GL``, EGL by default, as ``course.envs``
  sets it), in a child process, so that a broken GL driver cannot take the doctor down;
* **course package**: the ``course`` that Python imports is the one beside this grader, and
  every ``from course... import name`` in the notebooks finds its name.

Each finding says what differs and what to do. ``check()`` in a notebook points here when a
public check fails in a way that smells of a version clash (:func:`smells_like_version_clash`).
"""

from __future__ import annotations

import ast
import hashlib
import importlib
import importlib.metadata
import json
import os
import re
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

from grader import REPO_ROOT

FINGERPRINTS = Path(__file__).resolve().parent / "fingerprints.json"
PACKAGES = ("torch", "numpy", "gymnasium", "mujoco")
ENVS = ("CartPole-v1", "Pendulum-v1", "HalfCheetah-v5")
STEPS = 100
DECIMALS = 5
SEED = 0
FIX = "run `./dev setup` in the course folder (it reinstalls the pinned versions from pyproject.toml)"


@dataclass(frozen=True)
class Finding:
    what: str  # "numpy", "rollout HalfCheetah-v5", ...
    ok: bool
    detail: str  # what was found (and, when not ok, what differs)
    fix: str = ""  # what to do, when not ok


# --------------------------------------------------------------------------- versions

def pinned_versions(pyproject: Path = REPO_ROOT / "pyproject.toml") -> dict[str, str]:
    """``{"python": "3.11", "torch": "2.13.0", ...}`` as pyproject.toml pins them."""
    if not pyproject.is_file():
        return {}
    project = tomllib.loads(pyproject.read_text())["project"]
    pins = {}
    for req in project.get("dependencies", []):
        m = re.match(r"^([A-Za-z0-9_.\-]+)(\[[^\]]*\])?==([^;\s]+)", req)
        if m and m.group(1).lower() in PACKAGES:
            pins[m.group(1).lower()] = m.group(3)
    m = re.search(r">=\s*(\d+\.\d+)", project.get("requires-python", ""))
    if m:
        pins["python"] = m.group(1)
    return pins


def installed_versions() -> dict[str, str | None]:
    """Python's ``major.minor.micro`` and each package's installed version (None: not installed)."""
    out: dict[str, str | None] = {"python": ".".join(map(str, sys.version_info[:3]))}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def _base(version: str) -> str:
    return version.split("+")[0]  # 2.13.0+cpu -> 2.13.0


def version_findings(installed: dict | None = None, pins: dict | None = None) -> list[Finding]:
    installed = installed_versions() if installed is None else installed
    pins = pinned_versions() if pins is None else pins
    out = []
    py, want_py = installed["python"], pins.get("python")
    if want_py and not (py == want_py or py.startswith(want_py + ".")):
        out.append(Finding("python", False, f"Python {py}; the course needs Python {want_py}",
                           f"install Python {want_py} and {FIX}"))
    else:
        out.append(Finding("python", True, f"Python {py}"))
    for name in PACKAGES:
        have, want = installed.get(name), pins.get(name)
        if have is None:
            out.append(Finding(name, False, f"{name} is not installed (the course pins {want})", FIX))
        elif want and _base(have) != want:
            out.append(Finding(name, False, f"{name} {have} is installed; the course pins {want}", FIX))
        elif name == "torch" and "+cu" in have:
            out.append(Finding(name, False, f"torch {have} is a CUDA build; the course uses the CPU build", FIX))
        else:
            out.append(Finding(name, True, f"{name} {have}"))
    return out


def version_differences() -> list[str]:
    """One line per package whose installed version is not the pinned one (cheap: no import)."""
    return [f.detail for f in version_findings() if not f.ok]


# --------------------------------------------------------------------------- rollouts

def _action(space, t: int):
    """A fixed action sequence: cycle through a discrete space; a slow sweep of a box."""
    import numpy as np

    if hasattr(space, "n"):
        return int(t % space.n)
    low, high = np.asarray(space.low, dtype=np.float64), np.asarray(space.high, dtype=np.float64)
    phase = 0.3 * t + np.arange(low.size).reshape(low.shape)
    return (low + (high - low) * (0.5 + 0.5 * np.sin(phase))).astype(space.dtype)


def rollout_fingerprint(env_id: str, steps: int = STEPS, decimals: int = DECIMALS) -> str:
    """sha256 (16 hex digits) of ``steps`` observations of ``env_id`` under fixed actions, seeded,
    rounded to ``decimals`` (an episode that ends is reset and continues)."""
    import numpy as np

    from course.envs import make_env

    env = make_env(env_id, seed=SEED)
    try:
        obs, _ = env.reset()
        rows = [np.asarray(obs, dtype=np.float64).ravel()]
        for t in range(steps - 1):
            obs, _, terminated, truncated, _ = env.step(_action(env.action_space, t))
            if terminated or truncated:
                obs, _ = env.reset()
            rows.append(np.asarray(obs, dtype=np.float64).ravel())
    finally:
        env.close()
    data = np.round(np.stack(rows), decimals) + 0.0  # + 0.0: -0.0 and 0.0 hash alike
    return hashlib.sha256(data.tobytes()).hexdigest()[:16]


def recorded() -> dict:
    return json.loads(FINGERPRINTS.read_text()) if FINGERPRINTS.is_file() else {}


def record() -> Path:
    """Write ``grader/fingerprints.json`` from this machine (an instructor's step, after a pin changes)."""
    data = {"recorded_with": installed_versions(), "steps": STEPS, "decimals": DECIMALS, "seed": SEED,
            "rollouts": {env_id: rollout_fingerprint(env_id) for env_id in ENVS}}
    FINGERPRINTS.write_text(json.dumps(data, indent=2) + "\n")
    return FINGERPRINTS


def rollout_findings(fingerprint=rollout_fingerprint, reference: dict | None = None) -> list[Finding]:
    reference = recorded() if reference is None else reference
    if not reference.get("rollouts"):
        return [Finding("rollouts", False, f"no recorded fingerprint ({FINGERPRINTS.name} is missing)",
                        "an instructor runs `grader doctor --record` on the reference set-up")]
    then = reference.get("recorded_with", {})
    now = installed_versions()
    moved = [f"{n} {then.get(n)} -> {now.get(n)}" for n in ("python", *PACKAGES) if then.get(n) != now.get(n)]
    out = []
    for env_id, want in reference["rollouts"].items():
        try:
            have = fingerprint(env_id)
        except Exception as err:  # noqa: BLE001 -- the finding says what broke
            out.append(Finding(f"rollout {env_id}", False, f"{env_id} could not be run: {type(err).__name__}: {err}",
                               FIX))
            continue
        if have == want:
            out.append(Finding(f"rollout {env_id}", True, f"{env_id} rollout matches the recorded one"))
        elif moved:
            out.append(Finding(f"rollout {env_id}", False,
                               f"{env_id}: {STEPS} steps under fixed actions give other observations than the "
                               f"recorded ones (fingerprint {have}, recorded {want}); versions differ from the "
                               f"recording: {', '.join(moved)}", FIX))
        else:
            out.append(Finding(f"rollout {env_id}", False,
                               f"{env_id}: other observations than the recorded ones (fingerprint {have}, "
                               f"recorded {want}) with the same versions: floating point differs on this CPU",
                               "results may differ from the notebook's in the last digits; nothing to install. "
                               "An instructor whose reference machine this is runs `grader doctor --record`"))
    return out


# --------------------------------------------------------------------------- rendering, course

_RENDER = """
import numpy as np
from course.envs import make_env
env = make_env("HalfCheetah-v5", seed=0, render_mode="rgb_array", width=64, height=64)
env.reset()
frame = env.render()
env.close()
assert frame is not None and frame.shape == (64, 64, 3), getattr(frame, "shape", None)
assert frame.std() > 0, "a blank frame"
"""


def render_finding(timeout_s: float = 60.0) -> Finding:
    gl = os.environ.get("MUJOCO_GL", "egl")
    env = {**os.environ, "MUJOCO_GL": gl, "PYTHONPATH": os.pathsep.join([str(REPO_ROOT), os.environ.get("PYTHONPATH", "")])}
    try:
        proc = subprocess.run([sys.executable, "-c", _RENDER], env=env, capture_output=True, text=True,
                              timeout=timeout_s, cwd=REPO_ROOT)
    except subprocess.TimeoutExpired:
        proc = None
    if proc is not None and proc.returncode == 0:
        return Finding("rendering", True, f"MuJoCo renders offscreen (MUJOCO_GL={gl})")
    why = "no frame within a minute" if proc is None else (proc.stderr.strip().splitlines() or ["?"])[-1]
    return Finding("rendering", False, f"MuJoCo cannot render offscreen with MUJOCO_GL={gl}: {why}",
                   "only the notebooks' videos need it (grading does not): install EGL (Debian/Ubuntu: "
                   "`apt install libegl1`), or try MUJOCO_GL=osmesa (`apt install libosmesa6`)")


def notebook_course_imports(notebooks: Path = REPO_ROOT / "notebooks") -> dict[str, set[str]]:
    """``{"course.dqn": {"train_dqn", ...}}``: what the notebooks import from the course package."""
    wanted: dict[str, set[str]] = {}
    for nb in sorted(notebooks.glob("*.ipynb")):
        for cell in json.loads(nb.read_text()).get("cells", []):
            if cell.get("cell_type") != "code":
                continue
            src = "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]
            try:
                tree = ast.parse("\n".join("pass" if re.match(r"^\s*[%!]", ln) else ln for ln in src.split("\n")))
            except SyntaxError:
                continue
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "course":
                    wanted.setdefault(node.module, set()).update(a.name for a in node.names if a.name != "*")
                elif isinstance(node, ast.Import):
                    for a in node.names:
                        if a.name.split(".")[0] == "course":
                            wanted.setdefault(a.name, set())
    return wanted


def _importable_from(module, name: str) -> bool:
    """What ``from module import name`` finds: an attribute, or a submodule not yet imported."""
    if hasattr(module, name):
        return True
    try:
        importlib.import_module(f"{module.__name__}.{name}")
    except ImportError:
        return False
    return True


def course_findings(notebooks: Path = REPO_ROOT / "notebooks") -> list[Finding]:
    try:
        import course
    except ImportError as err:
        return [Finding("course package", False, f"`import course` fails: {err}",
                        "open the notebooks from the course folder, set up with `./dev setup`")]
    where = Path(course.__file__).resolve().parent
    if where != REPO_ROOT / "course":
        return [Finding("course package", False, f"Python imports course from {where}, not from {REPO_ROOT / 'course'}",
                        "another copy of the course is installed or first on sys.path: uninstall it "
                        "(`pip uninstall deep-rl-course`) and run `./dev setup` here")]
    missing = []
    for module, names in sorted(notebook_course_imports(notebooks).items()):
        try:
            mod = importlib.import_module(module)
        except ImportError as err:
            missing.append(f"{module} ({err})")
            continue
        missing += [f"{module}.{n}" for n in sorted(names) if not _importable_from(mod, n)]
    if missing:
        return [Finding("course package", False, f"the notebooks import what course/ lacks: {', '.join(missing)}",
                        "the notebooks and course/ come from different versions of the course: take both "
                        "from the same release (or `git pull`)")]
    return [Finding("course package", True, f"course/ at {where} has everything the notebooks import")]


# --------------------------------------------------------------------------- all of it

def diagnose() -> list[Finding]:
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=1) as pool:  # the render check's child process starts at once
        render = pool.submit(render_finding)
        found = [*version_findings(), *rollout_findings(), *course_findings()]
        return [*found, render.result()]


def format_findings(findings: list[Finding]) -> str:
    lines = []
    for f in findings:
        lines.append(f"  {'ok  ' if f.ok else 'DIFF'}  {f.detail}")
        if not f.ok and f.fix:
            lines.append(f"        -> {f.fix}")
    bad = sum(not f.ok for f in findings)
    lines.append("everything matches the course's set-up" if not bad else
                 f"{bad} difference{'s' if bad > 1 else ''} from the course's set-up (see -> for what to do)")
    return "\n".join(lines) + "\n"


_LIBS = r"(?:gymnasium|gym|torch|numpy|mujoco)"
_CLASH = (re.compile(r"\b(?:ImportError|ModuleNotFoundError|AttributeError)\b.*?"
                     rf"(?:module|from|named) '{_LIBS}(?:[.'])", re.S),
          re.compile(r"\b(?:ImportError|AttributeError)\b.*?\b(?:removed|renamed|deprecated)\b.*?"
                     rf"\b{_LIBS}\b", re.S | re.I))


def smells_like_version_clash(detail: str) -> bool:
    """An error that is most often another version of a course dependency: a module, a name or an
    attribute of gymnasium, torch, numpy or mujoco that does not exist
    (``AttributeError: module 'numpy' has no attribute 'float_'``, ``ImportError: cannot import
    name 'X' from 'gymnasium.wrappers'``, NumPy's own "`np.float_` was removed in the NumPy 2.0
    release"). A student's own bug on an array (``'numpy.ndarray' object has no attribute ...``)
    does not count."""
    return any(p.search(detail) for p in _CLASH)
