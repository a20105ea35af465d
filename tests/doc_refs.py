"""The resolver behind tests/test_docs.py: what README.md, CONTRIBUTING.md and docs/*.md name, and whether it exists in the code.

Reading the docs (inline code spans, fenced blocks, tables), the tree (the files git tracks, their top-level
names and classes, read with ast), names (paths, dotted module names, config keys, /tick fields, commands) and
the checks of each kind of name, each returning None or what is wrong. firmware_py and calibration are imported
to resolve a name; sim_harness and policies are read with ast (no MuJoCo or torch imported), but for the config
schema, whose `sim` and `harness` sections sim_harness.config declares (importing sim_harness loads Gymnasium's
registry, not MuJoCo).

The allow-lists below (RUN_ARTEFACTS, NOT_REFERENCES, THIRD_PARTY_NAMES) are names that look like references and
are not; each says what it is, and test_docs checks that each is still written somewhere.
"""
from __future__ import annotations

import ast
import dataclasses
import functools
import glob
import importlib
import re
import subprocess
import typing
from pathlib import Path

from firmware_py.config_loader import is_key, without_none

REPO = Path(__file__).resolve().parents[1]
DOC_FILES = ["README.md", "CONTRIBUTING.md"] + sorted(str(p.relative_to(REPO)) for p in (REPO / "docs").glob("*.md"))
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
    package (`path_tracker.PathTracker`, `maestro.protocol.decode_errors`)."""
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

def config_schema() -> type:
    """The config's root dataclass with every section: firmware_py.config.Config with sim_harness's `sim` and
    `harness` (sim_harness.config registers them; it imports no MuJoCo)."""
    import sim_harness.config  # noqa: F401 - registers the harness's sections
    from firmware_py.config import schema_root

    return schema_root()


def config_key_exists(key: str) -> bool:
    typ: typing.Any = config_schema()
    for part in re.sub(r"\[[^\]]*\]", "", key).split("."):
        if not dataclasses.is_dataclass(typ):
            return False  # a key below a scalar
        if part not in {f.name for f in dataclasses.fields(typ) if is_key(f)}:
            return False
        typ = without_none(typing.get_type_hints(typ)[part])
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
        return f"{name}: neither a config key (firmware_py.config.Config, sim_harness.config) nor a module name"
    if first[:1].isupper() and first in classes():
        attr = bare.split(".")[1]
        return None if class_has(first, attr) else f"{name}: class {first} has no attribute {attr!r}"
    if names_a_module(first):
        if resolve_dotted(bare) or tick_field_exists(bare):
            return None
        return f"{name}: not a module of the repository, or the name is not defined in it"
    return None  # a third-party name or a field of a record (mujoco.rollout, detections.fix_age_s)


# --------------------------------------------------------------------------------------------------- tests


# ------------------------------------------------------------------------------------------ commands, tables

def commands(prog: str) -> list[tuple[Ref, str]]:
    """(ref, command text) for every `python -m ...` / `make ...` in spans and fenced lines."""
    out = []
    for ref in all_refs():
        text = ref.text.split(" # ")[0] if ref.fenced else ref.text
        for m in re.finditer(r"(?:^|[\s;(`]|&&)(" + prog + r")(?=\s|$)", text):
            out.append((ref, text[m.start(1):]))
    return out


def package_source(top: str) -> str:
    return "\n".join((REPO / p).read_text(encoding="utf-8") for p in tracked()
                     if p.startswith(top + "/") and p.endswith(".py"))


@functools.cache
def makefile() -> tuple[set[str], set[str]]:
    text = (REPO / "Makefile").read_text(encoding="utf-8")
    targets = set(re.findall(r"^([\w-]+)\s*:(?!=)", text, re.M))
    variables = set(re.findall(r"^([A-Z_]+)\s*[?:]?=", text, re.M)) | set(re.findall(r"\$\(([A-Z_]+)\)", text))
    return targets, variables


def spans_all() -> list[Ref]:
    return [r for doc in DOC_FILES for r in spans(doc)]


def tables(doc: str) -> list[tuple[int, str, list[str], list[list[str]]]]:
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


def first_code(cell: str) -> str | None:
    m = re.search(r"`([^`]+)`", cell)
    return m.group(1) if m else None


SHIPPED_CONFIGS = ("firmware_py/configs/robot.yaml", "sim_harness/configs/harness.yaml")


def readme_layout_rows() -> dict[str, str]:
    for _, heading, _header, rows in tables("README.md"):
        if heading.strip("# ").lower() == "what is where":
            return {first_code(r[0]): r[1] for r in rows}
    raise AssertionError("README.md has no 'What is where' table")


def python_command_problems(ref: Ref, cmd: str) -> list[str]:
    """What is wrong with a `python -m MODULE [SUBCOMMAND] --flag ...` or `python tools/x.py --flag` the docs write:
    no such module, no __main__ or main guard, no such subcommand, a flag its source does not have."""
    words = cmd.split()
    if words[1] == "-m":
        module, rest = words[2], words[3:]
        if module.split(".")[0] not in PACKAGES:
            return []  # pytest, pip
        problem = module_command_problem(module, rest)
        if problem:
            return [f"{ref.where()}: {problem}"]
        source = package_source(module.split(".")[0])
    else:
        module, rest = words[1], words[2:]
        source = (REPO / module).read_text(encoding="utf-8") if (REPO / module).is_file() else ""
        if not source:
            return [f"{ref.where()}: no script {module}"]
    return [f"{ref.where()}: {flag} is not an option of {module}"
            for flag in re.findall(r"(?<![\w-])(--[a-z][\w-]*)", " ".join(rest)) if flag not in source]


def module_command_problem(module: str, rest: list[str]) -> str | None:
    """`python -m module rest...`: None if the module runs (a package's __main__ or a main guard) and has the
    subcommand rest[0] names, else what is wrong."""
    path = module_file(module)
    if path is None:
        return f"no module {module}"
    if path.endswith("__init__.py"):
        if path.replace("__init__.py", "__main__.py") not in tracked():
            return f"package {module} has no __main__.py"
        if rest and re.fullmatch(r"[a-z][a-z-]+", rest[0]) and f'"{rest[0]}"' not in package_source(module.split(".")[0]):
            return f"python -m {module} has no subcommand {rest[0]!r}"
    elif '__name__ == "__main__"' not in (REPO / path).read_text(encoding="utf-8"):
        return f"{path} has no main guard"
    return None


def table_section(heading: str) -> str | None:
    """The config section a table's heading names in backticks (`recovery:`, `localization.estimator`), if any."""
    return next((c.rstrip(":") for c in re.findall(r"`([^`]+)`", heading)
                 if c.rstrip(":").split(".")[0] in CONFIG_SECTIONS), None)


def section_fields(section: str) -> set[str]:
    """The keys of a config section (`recovery`, `sim.randomization`)."""
    typ: typing.Any = config_schema()
    for part in section.split("."):
        typ = without_none(typing.get_type_hints(typ)[part])
    return {f.name for f in dataclasses.fields(typ) if is_key(f)}


def table_section_keys(heading: str, first_column: str) -> tuple[str, set[str]] | None:
    """(section, its keys) for a table of config keys (first column `key`, under a heading naming the section)
    or of perturbation knobs (first column `knob`: sim.randomization less `enabled`); None for other tables."""
    if first_column == "knob":
        return "sim.randomization", section_fields("sim.randomization") - {"enabled"}
    section = table_section(heading) if first_column == "key" else None
    return None if section is None else (section, section_fields(section))
