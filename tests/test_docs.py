"""The docs against the code: README.md, CONTRIBUTING.md and docs/*.md may name only what exists.

Checked, for every inline code span (`...`) and every fenced block of README.md, CONTRIBUTING.md and docs/*.md:
- a repository path (`firmware_py/daemon/follow.py`, `sim_harness/twins/`, `tests/test_x.py::test_y`,
  `firmware_py/angles.py: wrap_angle`) exists, with the test function or top-level name it names; a path
  relative to a package (`controllers/los.py`, `twins/`) or a bare file name (`stage_timing.py`) exists
  somewhere in the tree; plain-text mentions of `docs/…` and `*.md` files exist too;
- a dotted module name (`firmware_py.gait.gait_angles`, `sim_harness.metrics.run_summary`, or one relative to
  a package, `path_tracker.PathTracker`) is a module, and the name after it is defined there; `Class.attr` names an
  attribute of that class. firmware_py and calibration are imported, sim_harness and policies read with ast
  (no MuJoCo, torch or Gymnasium imported);
- a dotted config key (`rates.tick_spin_ms`, `devices.joints.channels[i].neutral_us`) is a field of
  firmware_py.config.Config (with sim_harness.config's `sim` and `harness`), walking the section dataclasses (a
  list or dict field may end the walk);
- `python -m MODULE [SUBCOMMAND] --flag` runs (a package's __main__ or a module with a main guard), its
  subcommand and flags are in that package's source; `make TARGET VAR=…` names a Makefile target and variable;
- the tables that list a folder's modules, the devices.md tree and the config-key and perturbation-knob tables
  list exactly what the code has;
- README.md's "What is where" table has one row per top-level folder, each file it names exists in that
  folder, and the import layers it states are the import-linter contract in pyproject.toml.

Generated and run directories (runs/, build/, logs/), system paths and placeholders (DIR, RUN, <N>, …) are
skipped; the few other names that look like references but are not are listed in tests/doc_refs.py (the
resolver these tests use), each with its reason.
"""
from __future__ import annotations

import ast
import glob
import importlib
import re
import tomllib

import pytest

from tests.doc_refs import (
    CONFIG_SECTIONS,
    DOC_FILES,
    FILE_EXT,
    GENERATED_DEEPER,
    NOT_REFERENCES,
    PACKAGES,
    REPO,
    ROOTS,
    RUN_ARTEFACTS,
    SHIPPED_CONFIGS,
    THIRD_PARTY_NAMES,
    all_refs,
    check_dotted,
    check_path,
    class_attrs,
    classes,
    commands,
    config_key_exists,
    doc_text,
    dotted_refs,
    exists_anywhere,
    exists_in_repo,
    fenced_blocks,
    first_code,
    makefile,
    package_source,
    path_refs,
    python_command_problems,
    readme_layout_rows,
    skip_path,
    spans_all,
    table_section,
    table_section_keys,
    tables,
    top_level_names,
    tracked,
    tree,
)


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


def test_python_commands_in_the_docs_run():
    bad = [problem for ref, cmd in commands(r"python -m [\w.]+|python tools/\w+\.py")
           for problem in python_command_problems(ref, cmd)]
    assert not bad, "commands in the docs that do not exist:\n" + "\n".join(bad)


def test_options_in_the_docs_exist():
    """An option written on its own (`--harness-subset`, `--knobs K,K`) is an option of some command here."""
    source = "\n".join(package_source(top) for top in PACKAGES + ("tools",))
    source += (REPO / "Makefile").read_text(encoding="utf-8")
    bad = [f"{ref.where()}: {flag} is an option of no command"
           for ref in spans_all() if not ref.text.startswith(("python", ".venv", "make", "pytest", "ray", "rsync"))
           for flag in re.findall(r"(?<![\w-])(--[a-z][\w-]*)", ref.text) if flag not in source]
    assert not bad, "\n".join(bad)


def test_make_targets_in_the_docs_exist():
    targets, variables = makefile()
    bad = []
    for ref, cmd in commands(r"make"):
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


def test_module_tables_list_the_folder():
    """A table whose first column is `module` lists the modules of the folder its page is about (the `folder`
    in backticks in the page's title), every one of them and nothing else."""
    bad, seen = [], 0
    for doc in DOC_FILES:
        title = doc_text(doc).splitlines()[0]
        folder = first_code(title)
        for line, _, header, rows in tables(doc):
            if header[0].lower() != "module":
                continue
            seen += 1
            assert folder and (REPO / folder.rstrip("/")).is_dir(), f"{doc}:{line}: title names no folder"
            listed = {first_code(r[0]) for r in rows} - {None}
            actual = {p.name for p in (REPO / folder.rstrip("/")).glob("*.py")} - {"__init__.py"}
            for r in rows:  # `.method(...)` in a row: a method of a class of that module
                path = f"{folder.rstrip('/')}/{first_code(r[0])}"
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
    perturbation knob (sim_harness.config.RandomizationCfg)."""
    bad, seen = [], 0
    for doc in DOC_FILES:
        for line, heading, header, rows in tables(doc):
            section_keys = table_section_keys(heading, header[0].lower())
            if section_keys is None:
                continue
            seen += 1
            section, expected = section_keys
            listed = {k for r in rows for k in re.findall(r"`([^`]+)`", r[0])}
            bad += [f"{doc}:{line}: {section}.{key} is not a config key" for key in sorted(listed - expected)]
            bad += [f"{doc}:{line}: the table leaves out {section}.{key}" for key in sorted(expected - listed)]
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


def test_key_tables_give_the_shipped_values():
    """A key table with a `value` column under a heading saying "both configs" (or "both shipped configs") gives
    the value both shipped configs set."""
    from firmware_py.config import load_config

    configs = [load_config(str(REPO / p), require_files=False) for p in SHIPPED_CONFIGS]
    bad, seen = [], 0
    for doc in DOC_FILES:
        text = doc_text(doc)
        for line, heading, header, rows in tables(doc):
            if header[0].lower() != "key" or "value" not in [h.lower() for h in header]:
                continue
            section = table_section(heading)
            above = text[text.index(heading):].split("\n|")[0]
            if section is None or not re.search(r"both (shipped )?configs", heading + above):
                continue
            seen += 1
            col = [h.lower() for h in header].index("value")
            for r in rows:
                key, value = first_code(r[0]), r[col].strip()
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


def test_readme_layout_table_matches_the_tree():
    rows = readme_layout_rows()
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
                    next(rows for _, h, _, rows in tables("README.md") if h.strip("# ").lower() == "what is where"))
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
