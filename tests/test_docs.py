"""The docs against the code: README.md and docs/*.md may name only what exists.

Checked, for every inline code span (`...`) and every fenced block of README.md and docs/*.md:
- a repository path (`firmware_py/daemon/follow.py`, `sim_harness/twins/`, `tests/test_x.py::test_y`,
  `firmware_py/angles.py: wrap_angle`) exists, with the test function or top-level name it names; a path
  relative to a package (`controllers/los.py`, `twins/`) or a bare file name (`stage_timing.py`) exists
  somewhere in the tree; plain-text mentions of `docs/…` and `*.md` files exist too;
- a dotted module name (`firmware_py.gait.gait_angles`, `sim_harness.metrics.run_summary`, or one relative to
  a package, `paths.PathTracker`) is a module, and the name after it is defined there; `Class.attr` names an
  attribute of that class. firmware_py and calibration are imported, sim_harness and policies read with ast
  (no MuJoCo, torch or Gymnasium imported);
- a dotted config key (`rates.tick_spin_ms`, `devices.joints.channels[i].neutral_us`) is a field of
  firmware_py.config.Config, walking the section dataclasses (a list or dict field may end the walk);
- `python -m MODULE [SUBCOMMAND] --flag` runs (a package's __main__ or a module with a main guard), its
  subcommand and flags are in that package's source; `make TARGET VAR=…` names a Makefile target and variable;
- the tables that list a folder's modules, the devices.md tree and the config-key and perturbation-knob tables
  list exactly what the code has;
- README.md's "What is where" table has one row per top-level folder, each file it names exists in that
  folder, and the import layers it states are the import-linter contract in pyproject.toml.

Generated and run directories (runs/, build/, logs/), system paths and placeholders (DIR, RUN, <N>, …) are
skipped; the few other names that look like references but are not are listed below, each with its reason.
"""
from __future__ import annotations

import ast
import dataclasses
import functools
import glob
import importlib
import re
import subprocess
import tomllib
import typing
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOC_FILES = ["README.md"] + sorted(str(p.relative_to(REPO)) for p in (REPO / "docs").glob("*.md"))
PACKAGES = ("firmware_py", "sim_harness", "policies", "calibration")
IMPORTED = ("firmware_py", "calibration")  # light enough to import; the others are read with ast
ROOTS = PACKAGES + ("systemd", "tools", "docs", "tests", ".ci")
GENERATED = ("runs", "build", "logs", ".venv")  # written by runs, builds, `make logs`, `make install`
GENERATED_DEEPER = ("policies/runs",)  # training runs (git-ignored): policies.train's default --out
CONFIG_SECTIONS = ("robot", "gait", "rates", "localization", "pan", "controller", "task", "observation",
                   "reward", "startup", "devices", "logging", "recovery", "sim", "harness")
FILE_EXT = r"(?:py|md|yaml|yml|json|jsonl|csv|png|pdf|onnx|mcap|zip|pkl|toml|xml|sh|service|sysusers|example|txt|jpg)"

# Files a run writes (a harness or daemon run directory, a training run, a calibration, the analysis), named
# by the docs without their directory: they are not in the repository.
RUN_ARTEFACTS = {
    "summary.json", "config.yaml", "policy_card.json", "telemetry.mcap", "events.jsonl",  # a run directory
    ".summary.json.tmp",  # its temporary
    "run.json", "episodes.csv", "model.zip", "vecnormalize.pkl", "_vecnormalize.pkl",  # a training run
    "policy.onnx", "policy.json",  # a training run's export
    "trajectory.png", "timeseries.png", "timing.png", "lost_fix_frames.png",  # make analyze
    "tb/",  # a training run's TensorBoard folder
    "left15.jpg",  # one of the external chessboard photographs (/work/shared/external/chessboard-9x6/)
}

# Names in backticks that look like a module attribute or a config key and are neither; each says what it is.
NOT_REFERENCES = {
    "detector.free_detector": "a method of a pupil_apriltags.Detector instance (the third-party class)",
    "faults.controller": "a field of the run summary's `faults` counts (docs/faults.md), not sim_harness.faults",
    "faults.overrun": "as faults.controller",
    "faults.internal": "as faults.controller",
}


# Class-like names in backticks that are not ours: they must not be reported as missing classes.
THIRD_PARTY_NAMES = {
    "MjData", "MjModel", "MjSpec",  # MuJoCo
    "PortHandler",  # dynamixel-sdk (WaitingPortHandler subclasses it)
    "VideoCapture",  # OpenCV
    # systemd directives that docs/operations.md explains the unit leaves out on purpose
    "DeviceAllow", "PrivateDevices", "ProtectClock", "MemoryDenyWriteExecute",
    "mj_step",  # MuJoCo's step function
    "select",  # the system call the pan driver's port handler sleeps in
    "ASYNC_LOW_LATENCY",  # the Linux serial flag set_low_latency sets
    "DICT_4X4_50",  # an OpenCV aruco dictionary (the charuco default)
    "JOURNAL_STREAM",  # the environment variable systemd sets
}


# --------------------------------------------------------------------------------------------- reading the docs

@dataclasses.dataclass(frozen=True)
class Ref:
    doc: str
    line: int
    text: str
    fenced: bool = False

    def where(self) -> str:
        return f"{self.doc}:{self.line}: {self.text!r}"


@functools.cache
def doc_text(doc: str) -> str:
    return (REPO / doc).read_text(encoding="utf-8")


_FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.S | re.M)


def fenced_blocks(doc: str) -> list[tuple[int, str]]:
    text = doc_text(doc)
    return [(text.count("\n", 0, m.start(1)) + 1, m.group(1)) for m in _FENCE.finditer(text)]


@functools.cache
def spans(doc: str) -> tuple[Ref, ...]:
    """Inline code spans (outside fenced blocks; a span may continue on the next line), whitespace folded."""
    text = doc_text(doc)
    blanked = _FENCE.sub(lambda m: re.sub(r"[^\n]", " ", m.group(0)), text)
    out = []
    for m in re.finditer(r"`([^`]+?)`", blanked):
        if "\n\n" in m.group(1):
            continue
        out.append(Ref(doc, text.count("\n", 0, m.start()) + 1, " ".join(m.group(1).split())))
    return tuple(out)


def code_lines(doc: str) -> list[Ref]:
    """Every line of every fenced block, as a reference."""
    return [Ref(doc, start + i, line, fenced=True)
            for start, body in fenced_blocks(doc) for i, line in enumerate(body.splitlines())]


def all_refs() -> list[Ref]:
    return [r for doc in DOC_FILES for r in (*spans(doc), *code_lines(doc))]


# ------------------------------------------------------------------------------------------------ the tree

@functools.cache
def tracked() -> tuple[str, ...]:
    out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                         capture_output=True, text=True, check=True).stdout.split()
    return tuple(p for p in out if (REPO / p).exists())


@functools.cache
def tracked_dirs() -> frozenset[str]:
    dirs = set()
    for p in tracked():
        parts = p.split("/")[:-1]
        dirs.update("/".join(parts[:i]) for i in range(1, len(parts) + 1))
    return frozenset(dirs)


def exists_in_repo(path: str) -> bool:
    path = path.rstrip("/")
    return path in tracked() or path in tracked_dirs()


def exists_anywhere(rel: str) -> bool:
    """A path relative to some folder of the tree (`controllers/los.py`, `twins/`, `stage_timing.py`)."""
    rel = rel.rstrip("/")
    return any(p == rel or p.endswith("/" + rel) for p in (*tracked(), *tracked_dirs()))


@functools.cache
def tree(path: str) -> ast.Module:
    return ast.parse((REPO / path).read_text(encoding="utf-8"))


def top_level_names(path: str) -> set[str]:
    names = set()
    for node in tree(path).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
    return names


def class_attrs(cls: ast.ClassDef) -> set[str]:
    """Methods, class-level fields and the `self.x = ...` attributes of a class (its own body only)."""
    names = set()
    for node in cls.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
    for node in ast.walk(cls):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "self" \
                and isinstance(node.ctx, ast.Store):
            names.add(node.attr)
    return names


@functools.cache
def classes() -> dict[str, list[tuple[str, ast.ClassDef]]]:
    """Every class of the packages by name: (file, node), bases resolved by name within the tree."""
    out: dict[str, list] = {}
    for p in tracked():
        if p.endswith(".py") and p.split("/")[0] in PACKAGES + ("tools",):
            for node in ast.walk(tree(p)):
                if isinstance(node, ast.ClassDef):
                    out.setdefault(node.name, []).append((p, node))
    return out


def class_has(name: str, attr: str, seen=()) -> bool:
    for _, node in classes().get(name, []):
        if attr in class_attrs(node):
            return True
        for base in node.bases:
            base_name = base.id if isinstance(base, ast.Name) else getattr(base, "attr", None)
            if base_name and base_name not in seen and class_has(base_name, attr, (*seen, name)):
                return True
    return False


def module_file(dotted: str) -> str | None:
    """The file of a module of the repository (`firmware_py.devices` → firmware_py/devices/__init__.py)."""
    base = dotted.replace(".", "/")
    for cand in (base + ".py", base + "/__init__.py"):
        if cand in tracked():
            return cand
    if base in tracked_dirs() and any(p.startswith(base + "/") and p.endswith(".py") for p in tracked()):
        return base  # a namespace-like folder of modules
    return None


def module_has(dotted_module: str, names: list[str]) -> bool:
    """`names` (attribute, then an attribute of it) are defined in the module: imported if it is a firmware_py or
    calibration module, read with ast otherwise."""
    path = module_file(dotted_module)
    if path is None:
        return False
    if not names:
        return True
    head, rest = names[0], names[1:]
    if module_file(f"{dotted_module}.{head}"):
        return module_has(f"{dotted_module}.{head}", rest)
    if dotted_module.split(".")[0] in IMPORTED:
        obj = importlib.import_module(dotted_module)
        if not hasattr(obj, head):
            return False
        target = getattr(obj, head)
        for name in rest:
            if not hasattr(target, name) and not (isinstance(target, type) and class_has(target.__name__, name)):
                return False
            target = getattr(target, name, None)
        return True
    if not path.endswith(".py") or head not in top_level_names(path):
        return False
    return all(class_has(head, n) for n in rest[:1])


def resolve_dotted(name: str) -> bool:
    """A dotted name: a module of the repository and the attributes after it, absolute or relative to a
    package (`paths.PathTracker`, `maestro.protocol.decode_errors`)."""
    parts = name.split(".")
    candidates = [parts] if parts[0] in PACKAGES + ("tools",) else \
        [d.split("/") + parts for d in sorted(tracked_dirs()) if d.split("/")[0] in PACKAGES] + \
        [[pkg] + parts for pkg in PACKAGES]
    for cand in candidates:
        for cut in range(len(cand), 0, -1):
            mod = ".".join(cand[:cut])
            if module_file(mod) and cut > (len(cand) - len(parts)):
                if module_has(mod, cand[cut:]):
                    return True
                break
    return False


def names_a_module(first: str) -> bool:
    """`first` is the name of a module or package somewhere in the packages (so `first.x` is a reference)."""
    return any(module_file(f"{d.replace('/', '.')}.{first}") for d in tracked_dirs() if d.split("/")[0] in PACKAGES) \
        or first in PACKAGES + ("tools",)


# ------------------------------------------------------------------------------------------------ the config

def config_key_exists(key: str) -> bool:
    from firmware_py.config import Config

    typ: typing.Any = Config
    for part in re.sub(r"\[[^\]]*\]", "", key).split("."):
        if not dataclasses.is_dataclass(typ):
            return False  # a key below a scalar
        hints = typing.get_type_hints(typ)
        names = {f.name for f in dataclasses.fields(typ) if not f.metadata.get("copied_from")}
        if part not in names:
            return False
        typ = hints[part]
        if typing.get_origin(typ) in (typing.Union, __import__("types").UnionType):
            typ = next(a for a in typing.get_args(typ) if a is not type(None))
        if typing.get_origin(typ) is list:
            (item,) = typing.get_args(typ)
            if not dataclasses.is_dataclass(item):
                return True  # a list of values ends the walk
            typ = item
        elif typing.get_origin(typ) is dict or typ is dict:
            return True
    return True


def tick_field_exists(key: str) -> bool:
    """A field of the /tick message (firmware_py.telemetry.schemas.TICK_SCHEMA), e.g. controller.phi_o_rad."""
    from firmware_py.telemetry.schemas import TICK_SCHEMA

    node = TICK_SCHEMA
    for part in re.sub(r"\[[^\]]*\]", "", key).split("."):
        props = node.get("properties") or {}
        if part not in props:
            return False
        node = props[part]
    return True


def foxglove_schema_exists(name: str) -> bool:
    return f'"{name}"' in (REPO / "firmware_py/telemetry/foxglove.py").read_text(encoding="utf-8")


# ------------------------------------------------------------------------------------------ extracting names

_PLACEHOLDER = re.compile(r"[<>$~…]|\b[A-Z][A-Z_]*\b(?!-)|NNN|\.\.\.")  # DIR, RUN, X.yaml, FILE.yaml, <N>


def is_placeholder(tok: str) -> bool:
    return bool(_PLACEHOLDER.search(tok))


def expand_braces(tok: str) -> list[str]:
    m = re.search(r"\{([^{}]*,[^{}]*)\}", tok)
    if not m:
        return [tok]
    return [x for alt in m.group(1).split(",") for x in expand_braces(tok[:m.start()] + alt + tok[m.end():])]


_ROOTS_RE = "|".join(re.escape(r) for r in ROOTS)
_ROOT_PATH = re.compile(r"(?<![\w/.$-])((?:" + _ROOTS_RE + r")(?:/[\w.*{},\-]*)*)(::\w+)?")
_REL_PATH = re.compile(r"(?<![\w/.$-])((?:[\w{},*\-]+/)+(?:[\w{},*\-]+\." + FILE_EXT + r")?)(?![\w/])")
_BARE_FILE = re.compile(r"(?<![\w/.$-])([\w{},\-]+\." + FILE_EXT + r")(?![\w/])")
_DOTTED = re.compile(r"(?<![\w/.$-])([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)+)(\[[^\]]*\])*(?:\.[A-Za-z_]\w*)*(?![\w(]*[/])")


def path_refs(ref: Ref) -> list[tuple[str, str | None, str | None]]:
    """(path, test or attribute it names, kind) for each path in a span: kind root / rel / bare."""
    text = ref.text
    out = []
    taken: list[tuple[int, int]] = []
    for m in _ROOT_PATH.finditer(text):
        if m.group(1) in ROOTS and text[m.end(1):m.end(1) + 1] != "/":
            continue  # a bare word (`docs`, `tests`, `firmware_py`): not a path
        attr = None
        after = re.match(r":\s+(\w+)", text[m.end():])
        if after and m.group(1).endswith(".py"):
            attr = after.group(1)
        out.append((m.group(1), (m.group(2) or "")[2:] or attr, "root"))
        taken.append(m.span())
    for m in _REL_PATH.finditer(text):
        if any(a <= m.start() < b for a, b in taken) or m.group(1).startswith("/"):
            continue
        attr = None
        after = re.match(r"(?::\s+|\.)(\w+)", text[m.end():])
        if after and m.group(1).endswith(".py"):
            attr = after.group(1)
        out.append((m.group(1), attr, "rel"))
        taken.append(m.span())
    for m in _BARE_FILE.finditer(text):
        if any(a <= m.start() < b for a, b in taken):
            continue
        out.append((m.group(1), None, "bare"))
    return out


def skip_path(path: str) -> bool:
    first = path.split("/")[0]
    deeper = any(path == g or path.startswith(g + "/") for g in GENERATED_DEEPER)
    return first in GENERATED or deeper or is_placeholder(path) or path.startswith((".", "*"))


def check_path(path: str, attr: str | None, kind: str) -> str | None:
    """None if the path exists (with the attribute or test it names), else what is wrong."""
    for p in expand_braces(path):
        if "*" in p:
            if kind != "root" or not glob.glob(str(REPO / p)):
                return f"{p}: no file matches"
            continue
        if kind == "root":
            found = exists_in_repo(p)
        elif kind == "rel":
            found = exists_anywhere(p) or p in RUN_ARTEFACTS
        else:
            found = exists_anywhere(p) or p in RUN_ARTEFACTS
        if not found:
            return f"{p}: no such file or folder"
        if attr and p.endswith(".py"):
            files = [p] if kind == "root" else [f for f in tracked() if f == p or f.endswith("/" + p)]
            if not any(attr in top_level_names(f) for f in files):
                return f"{p}: defines no {attr!r}"
    return None


def dotted_refs(ref: Ref) -> list[str]:
    text = re.sub(r"\([^()]*\)", "()", ref.text)  # call arguments are not names
    # a module written as a path, then a name: twins/maestro_wire.MaestroCommandParser
    text = re.sub(r"(?<![\w/.])((?:\w+/)+\w+)\.(?=[A-Za-z_]\w*(?![\w.]))",
                  lambda m: m.group(1).replace("/", ".") + ".", text)
    out = []
    for m in _DOTTED.finditer(text):
        name = m.group(0)
        if re.search(r"\." + FILE_EXT + "$", name) or re.match(r"[\w.]*\." + FILE_EXT + r"\b", text[m.start():]):
            continue  # a file name (robot.yaml, model.zip)
        out.append(name)
    return out


def check_dotted(name: str) -> str | None:
    bare = re.sub(r"\[[^\]]*\]", "", name)
    first = bare.split(".")[0]
    if bare in NOT_REFERENCES or first in ("self", "cfg", "np", "cv2", "os", "sys", "typing"):
        return None
    if first == "foxglove" and foxglove_schema_exists(bare):
        return None
    if first in CONFIG_SECTIONS:
        if config_key_exists(bare) or resolve_dotted(bare) or tick_field_exists(bare):
            return None
        return f"{name}: neither a config key (firmware_py.config.Config) nor a module name"
    if first[:1].isupper() and first in classes():
        attr = bare.split(".")[1]
        return None if class_has(first, attr) else f"{name}: class {first} has no attribute {attr!r}"
    if names_a_module(first):
        if resolve_dotted(bare) or tick_field_exists(bare):
            return None
        return f"{name}: not a module of the repository, or the name is not defined in it"
    return None  # a third-party name or a field of a record (mujoco.rollout, detections.fix_age_s)


# --------------------------------------------------------------------------------------------------- tests

def test_paths_named_in_the_docs_exist():
    bad = []
    for ref in all_refs():
        command = re.search(r"python|(^|\s)--\w", ref.text)
        for path, attr, kind in path_refs(ref):
            if skip_path(path) or (command and kind != "root"):
                continue  # a command's own file arguments (--out sheets/, --map markers.yaml) are examples
            if kind == "root" and attr and ".py" in path and (REPO / path).is_file() and path.startswith("tests/"):
                if attr not in top_level_names(path):
                    bad.append(f"{ref.where()}: {path} has no test {attr}")
                continue
            problem = check_path(path, attr, kind)
            if problem:
                bad.append(f"{ref.where()}: {problem}")
    assert not bad, "paths in the docs that do not exist:\n" + "\n".join(bad)


def test_files_mentioned_in_plain_text_exist():
    """`docs/x.md` and `X.md` written without backticks (e.g. "(docs/faults.md)") are links too."""
    bad = []
    for doc in DOC_FILES:
        for i, line in enumerate(doc_text(doc).splitlines(), 1):
            for m in re.finditer(r"(?<![\w/.-])((?:docs|firmware_py|sim_harness|policies|calibration|tools|systemd|tests)"
                                 r"/[\w./*-]*\w|[A-Za-z_]+\.md)\b", line):
                path = m.group(1)
                if any(path == g or path.startswith(g + "/") for g in GENERATED_DEEPER):
                    continue  # training runs: written by policies.train, not in the repository
                if "*" in path:
                    if not glob.glob(str(REPO / path)):
                        bad.append(f"{doc}:{i}: {path}")
                elif not (exists_in_repo(path) or exists_anywhere(path)):
                    bad.append(f"{doc}:{i}: {path}")
    assert not bad, "files the docs mention that do not exist:\n" + "\n".join(bad)


def test_dotted_names_in_the_docs_exist():
    bad = []
    for ref in all_refs():
        if ref.fenced and not re.search(r"python|import|\bfrom\b", ref.text):
            continue  # a fenced block's prose-free lines (YAML, make recipes) are checked elsewhere
        for name in dotted_refs(ref):
            problem = check_dotted(name)
            if problem:
                bad.append(f"{ref.where()}: {problem}")
    assert not bad, "module, attribute or config names in the docs that do not exist:\n" + "\n".join(bad)


def test_class_names_in_the_docs_exist():
    """A span that is just a CamelCase name (`RenderedCamera`, `TechnicianIO(...)`) is defined in the packages,
    is a directive of the systemd unit, or is a third-party name listed above."""
    defined = set(classes())
    for p in tracked():
        if p.endswith(".py") and p.split("/")[0] in PACKAGES + ("tools",):
            defined |= top_level_names(p)
    unit = "\n".join((REPO / p).read_text(encoding="utf-8") for p in tracked() if p.startswith("systemd/"))
    bad = []
    for ref in spans_all():
        m = re.fullmatch(r"([A-Z][A-Za-z0-9]*[a-z][A-Za-z0-9]*)(\(.*\))?", ref.text)
        if m and m.group(1) not in defined | THIRD_PARTY_NAMES | {"None", "False", "True"} \
                and not re.search(f"^{m.group(1)}=", unit, re.M):
            bad.append(f"{ref.where()}: {m.group(1)} is defined nowhere")
    assert not bad, "\n".join(bad)


def test_functions_and_constants_in_the_docs_exist():
    """A span that is a call (`give_up_reason(t)`, `build_model(marker_map=None, *, timestep_s=None) -> MjModel`)
    names a function or method of the packages; one in CAPITALS (`HEARTBEAT_MISSES`) a name assigned there or
    a variable of the Makefile."""
    defs, assigned = set(), set()
    for p in tracked():
        if p.endswith(".py") and p.split("/")[0] in PACKAGES + ("tools",):
            assigned |= top_level_names(p)
            for node in ast.walk(tree(p)):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    defs.add(node.name)
                elif isinstance(node, ast.Assign):
                    assigned.update(getattr(t, "id", getattr(t, "attr", None)) for t in node.targets)
    assigned |= makefile()[1]
    bad = []
    for ref in spans_all():
        call = re.fullmatch(r"([a-z_][a-z0-9_]*)\(.*\)(?:\s*->.*)?", ref.text)
        if call and call.group(1) not in defs | THIRD_PARTY_NAMES:
            bad.append(f"{ref.where()}: no function or method {call.group(1)}")
        const = re.fullmatch(r"([A-Z][A-Z0-9_]{3,})", ref.text)
        if const and const.group(1) not in assigned | THIRD_PARTY_NAMES:
            bad.append(f"{ref.where()}: {const.group(1)} is assigned nowhere")
    assert not bad, "\n".join(bad)


def _commands(prog: str) -> list[tuple[Ref, str]]:
    """(ref, command text) for every `python -m ...` / `make ...` in spans and fenced lines."""
    out = []
    for ref in all_refs():
        text = ref.text.split(" # ")[0] if ref.fenced else ref.text
        for m in re.finditer(r"(?:^|[\s;(`]|&&)(" + prog + r")(?=\s|$)", text):
            out.append((ref, text[m.start(1):]))
    return out


def _package_source(top: str) -> str:
    return "\n".join((REPO / p).read_text(encoding="utf-8") for p in tracked()
                     if p.startswith(top + "/") and p.endswith(".py"))


def test_python_commands_in_the_docs_run():
    bad = []
    for ref, cmd in _commands(r"python -m [\w.]+|python tools/\w+\.py"):
        words = cmd.split()
        if words[1] == "-m":
            module = words[2]
            rest = words[3:]
            if module.split(".")[0] not in PACKAGES:
                continue  # pytest, pip
            path = module_file(module)
            if path is None:
                bad.append(f"{ref.where()}: no module {module}")
                continue
            if path.endswith("__init__.py"):
                main = path.replace("__init__.py", "__main__.py")
                if main not in tracked():
                    bad.append(f"{ref.where()}: package {module} has no __main__.py")
                    continue
            elif '__name__ == "__main__"' not in (REPO / path).read_text(encoding="utf-8"):
                bad.append(f"{ref.where()}: {path} has no main guard")
                continue
            source = _package_source(module.split(".")[0])
            if rest and re.fullmatch(r"[a-z][a-z-]+", rest[0]) and path.endswith("__init__.py") \
                    and f'"{rest[0]}"' not in source:
                bad.append(f"{ref.where()}: python -m {module} has no subcommand {rest[0]!r}")
        else:
            path = words[1]
            rest = words[2:]
            source = (REPO / path).read_text(encoding="utf-8") if (REPO / path).is_file() else ""
            if not source:
                bad.append(f"{ref.where()}: no script {path}")
                continue
        for flag in re.findall(r"(?<![\w-])(--[a-z][\w-]*)", " ".join(rest)):
            if flag not in source:
                bad.append(f"{ref.where()}: {flag} is not an option of {words[2] if words[1] == '-m' else words[1]}")
    assert not bad, "commands in the docs that do not exist:\n" + "\n".join(bad)


def test_options_in_the_docs_exist():
    """An option written on its own (`--harness-subset`, `--knobs K,K`) is an option of some command here."""
    source = "\n".join(_package_source(top) for top in PACKAGES + ("tools",))
    source += (REPO / "Makefile").read_text(encoding="utf-8")
    bad = [f"{ref.where()}: {flag} is an option of no command"
           for ref in spans_all() if not ref.text.startswith(("python", ".venv", "make", "pytest", "ray", "rsync"))
           for flag in re.findall(r"(?<![\w-])(--[a-z][\w-]*)", ref.text) if flag not in source]
    assert not bad, "\n".join(bad)


@functools.cache
def makefile() -> tuple[set[str], set[str]]:
    text = (REPO / "Makefile").read_text(encoding="utf-8")
    targets = set(re.findall(r"^([\w-]+)\s*:(?!=)", text, re.M))
    variables = set(re.findall(r"^([A-Z_]+)\s*[?:]?=", text, re.M)) | set(re.findall(r"\$\(([A-Z_]+)\)", text))
    return targets, variables


def test_make_targets_in_the_docs_exist():
    targets, variables = makefile()
    bad = []
    for ref, cmd in _commands(r"make"):
        words = cmd.split()
        if len(words) < 2 or not re.fullmatch(r"[a-z][\w-]*", words[1]) or words[1] in ("on", "it", "the"):
            if len(words) >= 2 and re.fullmatch(r"[A-Z_]+=\S*", words[1]):
                words = ["make", "", *words[1:]]  # `make RUN=...`: the default target with a variable
            else:
                continue
        if words[1] and words[1] not in targets:
            bad.append(f"{ref.where()}: make {words[1]}: no such target in the Makefile")
        for var in re.findall(r"(?<![\w-])\[?([A-Z][A-Z_]+)=", " ".join(words[2:])):
            if var not in variables:
                bad.append(f"{ref.where()}: make {words[1]} {var}=: the Makefile does not read {var}")
    assert not bad, "make targets and variables in the docs that do not exist:\n" + "\n".join(bad)


def test_config_keys_in_the_docs_exist():
    """Also the `section: {key: value}` and `key: value` spans whose section is a config section."""
    bad = []
    for ref in spans_all():
        m = re.fullmatch(r"([a-z_]+(?:\.[a-z_]+)*):\s*\{(.*)\}", ref.text)
        if m and m.group(1).split(".")[0] in CONFIG_SECTIONS:
            for key in re.findall(r"(\w+):", m.group(2)):
                if not config_key_exists(f"{m.group(1)}.{key}"):
                    bad.append(f"{ref.where()}: {m.group(1)}.{key} is not a config key")
    assert not bad, "\n".join(bad)


def spans_all() -> list[Ref]:
    return [r for doc in DOC_FILES for r in spans(doc)]


def _tables(doc: str) -> list[tuple[int, str, list[str], list[list[str]]]]:
    """(line, heading above it, header cells, rows) of every markdown table."""
    out, heading, lines = [], "", doc_text(doc).splitlines()
    i = 0
    while i < len(lines):
        if lines[i].startswith("#"):
            heading = lines[i]
        if lines[i].startswith("|") and i + 1 < len(lines) and re.match(r"\|\s*:?-", lines[i + 1]):
            header = [c.strip() for c in lines[i].strip("|").split("|")]
            rows, j = [], i + 2
            while j < len(lines) and lines[j].startswith("|"):
                rows.append([c.strip() for c in re.split(r"(?<!\\)\|", lines[j].strip().strip("|"))])
                j += 1
            out.append((i + 1, heading, header, rows))
            i = j
            continue
        i += 1
    return out


def _first_code(cell: str) -> str | None:
    m = re.search(r"`([^`]+)`", cell)
    return m.group(1) if m else None


def test_module_tables_list_the_folder():
    """A table whose first column is `module` lists the modules of the folder its page is about (the `folder`
    in backticks in the page's title), every one of them and nothing else."""
    bad, seen = [], 0
    for doc in DOC_FILES:
        title = doc_text(doc).splitlines()[0]
        folder = _first_code(title)
        for line, _, header, rows in _tables(doc):
            if header[0].lower() != "module":
                continue
            seen += 1
            assert folder and (REPO / folder.rstrip("/")).is_dir(), f"{doc}:{line}: title names no folder"
            listed = {_first_code(r[0]) for r in rows} - {None}
            actual = {p.name for p in (REPO / folder.rstrip("/")).glob("*.py")} - {"__init__.py"}
            for r in rows:  # `.method(...)` in a row: a method of a class of that module
                path = f"{folder.rstrip('/')}/{_first_code(r[0])}"
                if not (REPO / path).is_file():
                    continue
                own = set().union(*[class_attrs(n) for n in ast.walk(tree(path)) if isinstance(n, ast.ClassDef)])
                for method in re.findall(r"`\.(\w+)", " ".join(r[1:])):
                    if method not in own:
                        bad.append(f"{doc}:{line}: no class of {path} has .{method}")
            for name in sorted(listed - actual):
                bad.append(f"{doc}:{line}: {name} is not in {folder}")
            for name in sorted(actual - listed):
                bad.append(f"{doc}:{line}: {folder} has {name}, which the table leaves out")
    assert seen >= 2
    assert not bad, "\n".join(bad)


def test_tree_blocks_list_the_folders():
    """A fenced tree (`folder/` on its own line, then `  name.py  what` lines) lists that folder exactly."""
    bad, seen = [], 0
    for doc in DOC_FILES:
        for start, body in fenced_blocks(doc):
            folder, listed = None, {}
            for i, line in enumerate(body.splitlines() + [""]):
                head = re.fullmatch(r"([\w/]+/)", line.strip()) if not line.startswith(" ") else None
                if head or not line.strip():
                    if folder:
                        seen += 1
                        actual = {p.name + ("/" if p.is_dir() else "") for p in (REPO / folder).iterdir()
                                  if p.name not in ("__init__.py", "__pycache__")}
                        for name in sorted(set(listed) - actual):
                            bad.append(f"{doc}:{listed[name]}: {folder}{name} does not exist")
                        for name in sorted(actual - set(listed)):
                            bad.append(f"{doc}:{start}: {folder} has {name}, which the tree leaves out")
                    folder, listed = (head.group(1) if head and (REPO / head.group(1)).is_dir() else None), {}
                    continue
                m = re.match(r"  ([\w.]+/?)\s", line + " ")
                if folder and m:
                    listed[m.group(1)] = start + i
    assert seen >= 2
    assert not bad, "\n".join(bad)


def test_key_tables_list_the_config_section():
    """A table of config keys (first column `key`) under a heading that names its section (`recovery:`,
    `localization.estimator`) has every key of that section, and the knob table of the harness every
    perturbation knob (firmware_py.config.RandomizationCfg)."""
    from firmware_py.config import Config, RandomizationCfg

    def section_fields(section: str) -> set[str]:
        typ: typing.Any = Config
        for part in section.split("."):
            typ = typing.get_type_hints(typ)[part]
            if typing.get_origin(typ) in (typing.Union, __import__("types").UnionType):
                typ = next(a for a in typing.get_args(typ) if a is not type(None))
        return {f.name for f in dataclasses.fields(typ) if not f.metadata.get("copied_from")}

    bad, seen = [], 0
    for doc in DOC_FILES:
        for line, heading, header, rows in _tables(doc):
            if header[0].lower() == "key":
                section = next((c.rstrip(":") for c in re.findall(r"`([^`]+)`", heading)
                                if c.rstrip(":").split(".")[0] in CONFIG_SECTIONS), None)
                if section is None:
                    continue
                expected = section_fields(section)
            elif header[0].lower() == "knob":
                expected = {f.name for f in dataclasses.fields(RandomizationCfg)} - {"enabled"}
                section = "sim.randomization"
            else:
                continue
            seen += 1
            listed = {k for r in rows for k in re.findall(r"`([^`]+)`", r[0])}
            for key in sorted(listed - expected):
                bad.append(f"{doc}:{line}: {section}.{key} is not a config key")
            for key in sorted(expected - listed):
                bad.append(f"{doc}:{line}: the table leaves out {section}.{key}")
    assert seen >= 3
    assert not bad, "\n".join(bad)


def test_api_sections_list_the_module():
    """A section titled `API (path.py)` names every public function and class of that file, and nothing else."""
    seen = 0
    for doc in DOC_FILES:
        for m in re.finditer(r"^## API \(([\w/]+\.py)\)\n(.*?)(?=^#|\Z)", doc_text(doc), re.S | re.M):
            seen += 1
            path, body = m.group(1), m.group(2)
            public = {n.name for n in tree(path).body if isinstance(n, (ast.FunctionDef, ast.ClassDef))
                      and not n.name.startswith("_")}
            named = {re.match(r"\w+", c).group(0) for c in re.findall(r"`([^`]+)`", body) if re.match(r"\w+", c)}
            assert not public - named, f"{doc}: the API of {path} leaves out {sorted(public - named)}"
            assert not named - public, f"{doc}: {path} has no {sorted(named - public)}"
    assert seen >= 1


def test_signatures_in_code_blocks_match():
    """`Class(arg, *, kw=default, ...)` written in a fenced block, for a firmware_py class: every parameter it
    names is one of the constructor's (the docs' signature blocks of the drivers)."""
    import inspect

    seen, bad = 0, []
    for doc in DOC_FILES:
        for start, body in fenced_blocks(doc):
            text = re.sub(r"\n\s+", " ", body)  # a signature continued on the next lines
            for m in re.finditer(r"^([A-Z]\w+)\(([^()]*(?:\([^()]*\)[^()]*)*)\)", text, re.M):
                homes = [p for p, _ in classes().get(m.group(1), []) if p.startswith("firmware_py/")]
                if not homes:
                    continue
                cls = getattr(importlib.import_module(homes[0][:-3].replace("/", ".")), m.group(1))
                params = set(inspect.signature(cls).parameters)
                args = re.sub(r"\([^()]*\)|\[[^\]]*\]", "", m.group(2))
                names = [a.split("=")[0].strip() for a in args.split(",")]
                seen += 1
                for name in names:
                    if re.fullmatch(r"[a-z_]\w*", name) and name not in params:
                        bad.append(f"{doc}:{start}: {m.group(1)} has no parameter {name!r} ({sorted(params)})")
    assert seen >= 4
    assert not bad, "\n".join(bad)


def test_systemd_settings_in_the_docs_match_the_unit():
    """`Directive=value` for a directive the unit or its drop-ins set is what they set."""
    files = [p for p in tracked() if p.startswith("systemd/") and not p.endswith(".sh")]
    lines = {ln.strip() for p in files for ln in (REPO / p).read_text(encoding="utf-8").splitlines()}
    directives = {ln.split("=")[0] for ln in lines if "=" in ln and not ln.startswith("#")}
    bad, seen = [], 0
    for ref in spans_all():
        m = re.fullmatch(r"([A-Z]\w+)=([\w@:.\- ]+)", ref.text)
        if m and m.group(1) in directives:
            seen += 1
            if ref.text not in lines:
                bad.append(f"{ref.where()}: the unit does not set {ref.text}")
    assert seen >= 10
    assert not bad, "\n".join(bad)


SHIPPED_CONFIGS = ("firmware_py/configs/robot.yaml", "sim_harness/configs/harness.yaml")


def test_key_tables_give_the_shipped_values():
    """A key table with a `value` column under a heading saying "both configs" (or "both shipped configs") gives
    the value both shipped configs set."""
    from firmware_py.config import load_config

    configs = [load_config(str(REPO / p), require_files=False) for p in SHIPPED_CONFIGS]
    bad, seen = [], 0
    for doc in DOC_FILES:
        text = doc_text(doc)
        for line, heading, header, rows in _tables(doc):
            if header[0].lower() != "key" or "value" not in [h.lower() for h in header]:
                continue
            section = next((c.rstrip(":") for c in re.findall(r"`([^`]+)`", heading)
                            if c.rstrip(":").split(".")[0] in CONFIG_SECTIONS), None)
            above = text[text.index(heading):].split("\n|")[0]
            if section is None or not re.search(r"both (shipped )?configs", heading + above):
                continue
            seen += 1
            col = [h.lower() for h in header].index("value")
            for r in rows:
                key, value = _first_code(r[0]), r[col].strip()
                for cfg, path in zip(configs, SHIPPED_CONFIGS):
                    node = cfg
                    for part in f"{section}.{key}".split("."):
                        node = getattr(node, part)
                    want = str(node).lower() if isinstance(node, bool) else node
                    got = value.lower() if isinstance(node, bool) else float(value)
                    if got != want:
                        bad.append(f"{doc}:{line}: {section}.{key} = {value} in the table, {node!r} in {path}")
    assert seen >= 2
    assert not bad, "\n".join(bad)


def _readme_layout_rows() -> dict[str, str]:
    for _, heading, _header, rows in _tables("README.md"):
        if heading.strip("# ").lower() == "what is where":
            return {_first_code(r[0]): r[1] for r in rows}
    raise AssertionError("README.md has no 'What is where' table")


def test_readme_layout_table_matches_the_tree():
    rows = _readme_layout_rows()
    top = {p.split("/")[0] + "/" for p in tracked() if "/" in p}
    assert set(rows) == top, (f"top-level folders missing from the table: {sorted(top - set(rows))}; "
                              f"rows for folders that do not exist: {sorted(set(rows) - top)}")
    bad = []
    for folder, what in rows.items():
        sub = folder  # a file may be named relative to the subfolder the cell named last: `daemon/`: `follow.py`
        for name in re.findall(r"`([^`]+)`", what):
            if not re.fullmatch(r"[\w./-]+(?:/|\." + FILE_EXT + ")", name):
                continue
            if (REPO / folder / name).exists():
                if name.endswith("/"):
                    sub = folder + name
            elif not (REPO / sub / name).exists() and not (name.split("/")[0] in ROOTS and exists_in_repo(name)):
                bad.append(f"{folder}: {name} is in neither {folder} nor {sub}")
    assert not bad, "\n".join(bad)


def test_every_doc_page_is_in_the_readme_read_column():
    read = " ".join(r[2] if len(r) > 2 else "" for r in
                    next(rows for _, h, _, rows in _tables("README.md") if h.strip("# ").lower() == "what is where"))
    missing = [d for d in DOC_FILES if d.startswith("docs/") and f"`{d}`" not in read]
    assert not missing, f"pages no row of README.md's 'What is where' table points to: {missing}"


def test_readme_states_the_import_contract():
    config = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["importlinter"]
    contracts = config["contracts"]
    layers = next(c["layers"] for c in contracts if c["type"] == "layers")
    readme = doc_text("README.md")
    assert " → ".join(layers) in readme, f"README.md should state the layers {' → '.join(layers)}"
    for c in contracts:
        if c["type"] == "forbidden" and c["source_modules"] == ["calibration"]:
            assert "calibration → firmware_py" in readme
        if c["type"] == "independence":
            inner = [m.split(".")[-1] for m in c["modules"]]
            assert re.search("`{}`, `{}` and `{}` do not import each other".format(*inner), readme), inner
    assert "lint-imports" in (REPO / "Makefile").read_text(encoding="utf-8")
    assert "make lint" in (REPO / ".ci/run").read_text(encoding="utf-8")


@pytest.mark.parametrize("name", sorted(NOT_REFERENCES) + sorted(THIRD_PARTY_NAMES) + sorted(RUN_ARTEFACTS))
def test_allow_lists_are_still_needed(name):
    """An allowed exception the docs no longer write is dropped from its list."""
    assert any(name in re.sub(r"\([^()]*\)", "()", r.text) for r in all_refs()), f"{name} is not in the docs any more"
