"""Fuzzing the URDF loader: seeded mutants of the shipped URDFs and of the Panda.

Each case takes one of four source files (``urdf/planar_2link_a``, ``planar_2link_b``,
``planar_4link`` and example-robot-data's 7-DOF Panda), applies one to three seeded
mutations (structural: delete, duplicate, swap, cycles, self-loops, missing links, wrong joint
types, long chains, wide trees; numeric: NaN, inf, 1e400, empty, garbage; textual: deep
nesting, huge files, truncation, entities) and hands the file to :func:`load_robot_model` in
a worker subprocess that runs under a wall-time limit and an address-space limit
(``resource.setrlimit``). A case passes when the loader either refuses the file with a
:class:`CoopreachError` or returns a model that also survives ``createData`` and one ``aba``
call with a finite result. Anything else -- another exception, a segfault, a hang, an
out-of-memory -- fails the test, naming the case, its seed and its mutations.

One worker loads many mutants and prints one JSON line per mutant; when it dies or stops
answering, the parent knows from the last line which mutant killed it, records that one as
a failure and starts a new worker for the rest.

Environment variables: ``COOPREACH_FUZZ_CASES`` (number of cases, default 300),
``COOPREACH_FUZZ_SEED`` (default 12) and ``COOPREACH_FUZZ_ONLY`` (comma-separated case
numbers, to replay failures), e.g.::

    COOPREACH_FUZZ_CASES=5000 python -m pytest -q tests/test_fuzz_urdf.py
"""

from __future__ import annotations

import copy
import json
import os
import random
import resource
import selectors
import shutil
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

FUZZ_CASES = int(os.environ.get("COOPREACH_FUZZ_CASES", "300"))
"""Number of mutants (300 in CI: about 10 s on one core of the 2-core CI machine)."""
FUZZ_SEED = int(os.environ.get("COOPREACH_FUZZ_SEED", "12"))
"""Seed of the whole run; case i draws from ``random.Random(f"{FUZZ_SEED}:{i}")``."""
CASE_TIMEOUT = 30.0
"""Wall time allowed for one mutant [s]: a healthy load takes < 0.1 s and a worker starts in
about 1 s, so 30 s only trips on a hang (load on a shared 2-core machine included)."""
MEMORY_LIMIT = 2 << 30
"""Address-space limit of a worker [bytes]: Python with Pinocchio maps ~0.45 GB; the largest
model the default guards let through (256 DOFs) needs ~0.54 GB per ``pin.Data``, and a load
creates two (the loader's check and the worker's)."""
STACK_LIMIT = 8 << 20
"""Stack limit of a worker [bytes]: Linux's usual default, so that crash thresholds (a
4,000-joint chain overflows Pinocchio's recursive parser) do not depend on the CI's ulimit."""

BAD_NUMBERS = ("nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e400", "-1e400", "1e308",
               "-1e308", "1e200", "1e-320", "", " ", "abc", "1,5", "0x10", "--1", "1_0", "-1",
               "0", "1e30", "-1e30", "1 2 3 4", "1 2", "\u221e")
"""Replacement values for numeric attributes (whole attribute or one component)."""
NUMERIC_ATTRIBUTES = {
    "mass": ("value",),
    "inertia": ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
    "origin": ("xyz", "rpy"),
    "axis": ("xyz",),
    "limit": ("lower", "upper", "effort", "velocity"),
    "dynamics": ("damping", "friction"),
    "box": ("size",),
    "cylinder": ("radius", "length"),
    "sphere": ("radius",),
    "mesh": ("scale",),
}
"""URDF elements that hold numbers, and their numeric attributes."""
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar",
               "spherical", "ball", "", "REVOLUTE", "revolute2", "screw")
"""Joint types a mutant may get: urdfdom's six, and some it does not know."""


# --------------------------------------------------------------------------------------------
# Mutations: each takes the tree (or the text) and a seeded rng, and returns a description
# --------------------------------------------------------------------------------------------
def _elements(root: ET.Element) -> list[tuple[ET.Element, ET.Element]]:
    """(parent, child) pairs of every element below the root, in document order."""
    return [(p, c) for p in root.iter() for c in p]


def _joints(root: ET.Element) -> list[ET.Element]:
    return root.findall("joint")


def _label(el: ET.Element) -> str:
    name = el.get("name")
    return f"<{el.tag} {name!r}>" if name is not None else f"<{el.tag}>"


def m_numeric(root: ET.Element, rng: random.Random) -> str | None:
    """Replace a numeric attribute (present or not), or one of its components, by nonsense."""
    cands = [el for el in root.iter() if el.tag in NUMERIC_ATTRIBUTES]
    if not cands:
        return None
    el = rng.choice(cands)
    attr = rng.choice(NUMERIC_ATTRIBUTES[el.tag])
    bad = rng.choice(BAD_NUMBERS)
    old = el.get(attr)
    parts = old.split() if old else []
    if len(parts) > 1 and rng.random() < 0.6:
        i = rng.randrange(len(parts))
        parts[i] = bad
        new = " ".join(parts)
    else:
        new = bad
    el.set(attr, new)
    return f"numeric {el.tag}.{attr}: {old!r} -> {new!r}"


def m_delete(root: ET.Element, rng: random.Random) -> str | None:
    """Delete a random element."""
    parent, child = rng.choice(_elements(root))
    parent.remove(child)
    return f"delete {_label(child)} from {_label(parent)}"


def m_duplicate(root: ET.Element, rng: random.Random) -> str | None:
    """Duplicate a random element next to itself."""
    parent, child = rng.choice(_elements(root))
    parent.insert(list(parent).index(child) + 1, copy.deepcopy(child))
    return f"duplicate {_label(child)} in {_label(parent)}"


def m_drop_attribute(root: ET.Element, rng: random.Random) -> str | None:
    """Remove one attribute of a random element."""
    cands = [el for el in root.iter() if el.attrib]
    el = rng.choice(cands)
    attr = rng.choice(sorted(el.attrib))
    del el.attrib[attr]
    return f"drop attribute {attr!r} of {_label(el)}"


def _link_refs(joint: ET.Element) -> tuple[ET.Element | None, ET.Element | None]:
    return joint.find("parent"), joint.find("child")


def m_swap_parent_child(root: ET.Element, rng: random.Random) -> str | None:
    """Swap the parent and child links of a joint."""
    joint = rng.choice(_joints(root))
    parent, child = _link_refs(joint)
    if parent is None or child is None:
        return None
    a, b = parent.get("link"), child.get("link")
    parent.set("link", b or "")
    child.set("link", a or "")
    return f"swap parent/child of {_label(joint)}"


def m_cycle(root: ET.Element, rng: random.Random) -> str | None:
    """Make a joint's child the root link (or its own grandparent): a kinematic loop."""
    joints = _joints(root)
    children = {j.find("child").get("link") for j in joints if j.find("child") is not None}
    links = [lk.get("name") for lk in root.findall("link")]
    roots = [n for n in links if n not in children]
    joint = rng.choice(joints)
    child = joint.find("child")
    if child is None or not roots:
        return None
    child.set("link", roots[0])
    return f"cycle: child of {_label(joint)} -> root link {roots[0]!r}"


def m_self_loop(root: ET.Element, rng: random.Random) -> str | None:
    """A joint whose parent is its child."""
    joint = rng.choice(_joints(root))
    parent, child = _link_refs(joint)
    if parent is None or child is None:
        return None
    child.set("link", parent.get("link") or "")
    return f"self-loop on {_label(joint)}"


def m_missing_link(root: ET.Element, rng: random.Random) -> str | None:
    """A joint that names a link the file does not have."""
    joint = rng.choice(_joints(root))
    ref = rng.choice([r for r in _link_refs(joint) if r is not None] or [None])
    if ref is None:
        return None
    ref.set("link", "no_such_link")
    return f"missing link: {ref.tag} of {_label(joint)} -> 'no_such_link'"


def m_joint_type(root: ET.Element, rng: random.Random) -> str | None:
    """Give a joint another (possibly unknown) type."""
    joint = rng.choice(_joints(root))
    new = rng.choice(JOINT_TYPES)
    old = joint.get("type")
    joint.set("type", new)
    return f"joint type of {_label(joint)}: {old!r} -> {new!r}"


def m_rename(root: ET.Element, rng: random.Random) -> str | None:
    """Give a link or joint an empty, duplicate or odd name."""
    cands = root.findall("link") + root.findall("joint")
    el = rng.choice(cands)
    same_kind = [c.get("name") or "" for c in cands if c.tag == el.tag]
    new = rng.choice(["", " ", rng.choice(same_kind), "\u00e9l\u00e9ment", "a" * 5000])
    label = _label(el)
    el.set("name", new)
    return f"rename {label} -> {new[:20]!r}"


def m_mimic(root: ET.Element, rng: random.Random) -> str | None:
    """Add a <mimic> that names a missing joint, the joint itself, or has bad numbers."""
    joint = rng.choice(_joints(root))
    target = rng.choice(["no_such_joint", joint.get("name") or "", _joints(root)[0].get("name")])
    ET.SubElement(joint, "mimic", joint=target or "", multiplier=rng.choice(BAD_NUMBERS),
                  offset="0")
    return f"mimic on {_label(joint)} -> {target!r}"


def _chain(root: ET.Element, rng: random.Random, n: int, branch: bool) -> str:
    """Add n revolute joints below a random link: one chain, or n branches (a wide tree)."""
    base = rng.choice(root.findall("link")).get("name") or ""
    parent = base
    for i in range(n):
        name = f"fz{rng.randrange(10**6)}_{i}"
        link = ET.SubElement(root, "link", name=name)
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "mass", value="0.1")
        ET.SubElement(inertial, "inertia", ixx="0.001", ixy="0", ixz="0", iyy="0.001",
                      iyz="0", izz="0.001")
        joint = ET.SubElement(root, "joint", name=f"{name}_joint", type="revolute")
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=name)
        ET.SubElement(joint, "origin", xyz="0.01 0 0")
        ET.SubElement(joint, "axis", xyz="0 0 1")
        ET.SubElement(joint, "limit", effort="1", velocity="1", lower="-1", upper="1")
        if not branch:
            parent = name
    return f"{'wide tree' if branch else 'long chain'} of {n} joints below {base!r}"


def m_long_chain(root: ET.Element, rng: random.Random) -> str | None:
    """A chain of 150 to 5,000 joints (Pinocchio's parser recursion overflows near 3,800)."""
    return _chain(root, rng, rng.choice([150, 250, 600, 1500, 5000]), branch=False)


def m_wide_tree(root: ET.Element, rng: random.Random) -> str | None:
    """120 to 1,200 branches of one joint each (many DOFs: createData memory grows as nv³;
    240 stays just below the default limit of 256 and must load within the memory limit)."""
    return _chain(root, rng, rng.choice([120, 240, 300, 1200]), branch=True)


def m_many_links(root: ET.Element, rng: random.Random) -> str | None:
    """Thousands of links that no joint connects (many roots)."""
    n = rng.choice([2, 1500])
    for i in range(n):
        ET.SubElement(root, "link", name=f"loose{i}")
    return f"{n} unconnected links"


def m_robot_root(root: ET.Element, rng: random.Random) -> str | None:
    """Rename the root element, or drop its name."""
    if rng.random() < 0.5:
        root.tag = rng.choice(["robots", "sdf", "Robot"])
        return f"root element -> <{root.tag}>"
    root.attrib.pop("name", None)
    return "drop the robot's name"


TREE_MUTATIONS = {
    m_numeric: 30, m_delete: 10, m_duplicate: 6, m_drop_attribute: 8, m_swap_parent_child: 4,
    m_cycle: 3, m_self_loop: 3, m_missing_link: 3, m_joint_type: 6, m_rename: 3, m_mimic: 2,
    m_long_chain: 3, m_wide_tree: 2, m_many_links: 1, m_robot_root: 1,
}
"""Tree mutations and their weights (numbers and element edits most, size attacks less)."""


def t_deep_nesting(text: str, rng: random.Random) -> tuple[str, str]:
    """Nest 100 to 100,000 elements inside the robot."""
    n = rng.choice([100, 1000, 100_000])
    return text.replace("</robot>", "<n>" * n + "</n>" * n + "</robot>", 1), \
        f"{n} nested elements"


def t_huge(text: str, rng: random.Random) -> tuple[str, str]:
    """Pad the file beyond 20 MB with a comment."""
    return text.replace("</robot>", "<!--" + "x" * (21 << 20) + "--></robot>", 1), \
        "21 MB comment"


def t_truncate(text: str, rng: random.Random) -> tuple[str, str]:
    """Cut the file at a random byte."""
    cut = rng.randrange(len(text))
    return text[:cut], f"truncate at byte {cut} of {len(text)}"


def t_garbage(text: str, rng: random.Random) -> tuple[str, str]:
    """Overwrite a few characters with random (also control and non-ASCII) characters."""
    chars = list(text)
    for _ in range(rng.randint(1, 5)):
        chars[rng.randrange(len(chars))] = chr(rng.choice([0, 1, 0x3C, 0x26, 0x22, 0xE9,
                                                           0xFFFE, rng.randrange(32, 127)]))
    return "".join(chars), "garbage characters"


def t_entity(text: str, rng: random.Random) -> tuple[str, str]:
    """An internal entity used as a number, or an external one (XXE)."""
    if rng.random() < 0.5:
        decl = '<!DOCTYPE robot [<!ENTITY m "1.0">]>'
        body = text.replace('value="', 'value="&m;', 1)
        what = "internal entity in a number"
    else:
        decl = '<!DOCTYPE robot [<!ENTITY x SYSTEM "file:///etc/hostname">]>'
        body = text.replace("</robot>", "<x>&x;</x></robot>", 1)
        what = "external entity (XXE)"
    head, sep, rest = body.partition("?>")
    return (head + sep + decl + rest if sep else decl + body), what


def t_encoding(text: str, rng: random.Random) -> tuple[str, str]:
    """Declare an unknown or wrong encoding."""
    enc = rng.choice(["bogus", "UTF-16", "latin-1"])
    body = text.split("?>", 1)[-1] if text.startswith("<?xml") else text
    return f'<?xml version="1.0" encoding="{enc}"?>' + body, f"encoding {enc!r}"


TEXT_MUTATIONS = {t_deep_nesting: 2, t_huge: 1, t_truncate: 3, t_garbage: 3, t_entity: 1,
                  t_encoding: 1}
"""Mutations of the serialised text, and their weights."""


# --------------------------------------------------------------------------------------------
# Cases
# --------------------------------------------------------------------------------------------
LOCK_VALUES = (0.3, -1.0, None, float("nan"), float("inf"), -float("inf"), 1e308, "abc", [1, 2],
               True)
"""Values a mutant's call may lock a joint at (JSON carries NaN and inf as Python writes them)."""


def draw_options(root: ET.Element, rng: random.Random) -> dict:
    """Keyword arguments of the load: visuals, locked joints, active joints (often none)."""
    options: dict = {}
    names = [j.get("name") or "" for j in root.findall("joint")] + ["no_such_joint"]
    if rng.random() < 0.15:
        options["with_visuals"] = True
    if rng.random() < 0.15:
        options["locked_joints"] = {rng.choice(names): rng.choice(LOCK_VALUES)
                                    for _ in range(rng.randint(1, 3))}
    if rng.random() < 0.1:
        options["active_joints"] = rng.choice(
            [rng.sample(names, rng.randint(0, len(names))), names[0], 7])
    return options


@dataclass(frozen=True)
class Case:
    """One mutant: its number, source file, mutations, load options and its file."""

    number: int
    source: str
    mutations: tuple[str, ...]
    options: dict
    path: Path

    def describe(self) -> str:
        return (f"case {self.number} (seed {FUZZ_SEED}; replay: COOPREACH_FUZZ_SEED={FUZZ_SEED} "
                f"COOPREACH_FUZZ_ONLY={self.number}): {self.source} with {list(self.mutations)}"
                f", load options {self.options}")


def source_files() -> dict[str, Path]:
    """The shipped planar URDFs and example-robot-data's Panda (installed wheel)."""
    from coopreach.model.robot_model import load_robot_model, mimic_locks

    files = {name: ROOT / "urdf" / f"{name}.urdf"
             for name in ("planar_2link_a", "planar_2link_b", "planar_4link")}
    # the fingers' <mimic> pair is refused unless locked (issue 25 D17); only the path is used
    files["panda"] = load_robot_model("panda", locked_joints=mimic_locks("panda")).urdf_path
    return files


def make_case(number: int, sources: dict[str, str], folder: Path) -> Case:
    """Draw case ``number``: everything comes from its own seeded rng, so it can be replayed."""
    rng = random.Random(f"{FUZZ_SEED}:{number}")
    source = rng.choice(sorted(sources))
    root = ET.fromstring(sources[source])
    done: list[str] = []
    n_mutations = rng.choice([1, 1, 1, 2, 2, 3])
    text_mutation = None
    if rng.random() < 0.1:
        text_mutation = rng.choices(list(TEXT_MUTATIONS), list(TEXT_MUTATIONS.values()))[0]
        n_mutations -= 1
    for _ in range(100):  # a mutation that does not apply (e.g. no joint left) is redrawn
        if len(done) == n_mutations:
            break
        mutate = rng.choices(list(TREE_MUTATIONS), list(TREE_MUTATIONS.values()))[0]
        try:
            what = mutate(root, rng)
        except IndexError:  # rng.choice of an empty list
            what = None
        if what is not None:
            done.append(what)
    options = draw_options(root, rng)
    text = '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode")
    if text_mutation is not None:
        text, what = text_mutation(text, rng)
        done.append(what)
    path = folder / f"case_{number:05d}.urdf"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    return Case(number, source, tuple(done), options, path)


# --------------------------------------------------------------------------------------------
# The worker (runs in a subprocess) and the parent that drives it
# --------------------------------------------------------------------------------------------
def _caused_by(exc: BaseException, kind: type) -> bool:
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, kind):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def classify(entry: dict) -> tuple[str, str]:
    """Load one mutant; return ("model" | "refused" | "bad", detail)."""
    import numpy as np
    import pinocchio as pin

    from coopreach.exceptions import CoopreachError
    from coopreach.model.robot_model import load_robot_model

    try:
        canary = entry.get("canary")
        if canary == "segv":
            os.kill(os.getpid(), signal.SIGSEGV)
        elif canary == "hang":
            time.sleep(3600)
        elif canary == "memory":
            bytearray(4 * MEMORY_LIMIT)
        elif canary == "raise":
            raise ValueError("canary")
        robot = load_robot_model(entry["path"], **entry.get("options", {}))
    except CoopreachError as exc:
        if _caused_by(exc, MemoryError):
            return "bad", f"{type(exc).__name__} hiding a MemoryError: {exc}"[:600]
        return "refused", f"{type(exc).__name__}: {exc}"[:600]
    except Exception as exc:  # anything else is what the fuzzer looks for
        return "bad", f"{type(exc).__name__}: {exc}"[:600]
    try:
        model = robot.model
        data = model.createData()
        a = pin.aba(model, data, robot.q_reference, np.zeros(model.nv), np.zeros(model.nv))
    except Exception as exc:
        return "bad", f"loaded, then createData/aba raised {type(exc).__name__}: {exc}"[:600]
    if not np.all(np.isfinite(a)):
        return "bad", f"loaded, but aba at q_reference gives {np.asarray(a).tolist()[:8]}"
    return "model", f"nq = {model.nq}, nv = {model.nv}"


def worker(manifest: str) -> None:
    """Answer one JSON line per manifest entry on the original stdout (fd 1 goes to stderr, so
    console_bridge's prints cannot corrupt the protocol)."""
    out = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    with open(manifest) as f:
        entries = [json.loads(line) for line in f]
    for entry in entries:
        start = time.monotonic()
        outcome, detail = classify(entry)
        out.write(json.dumps({"case": entry["case"], "outcome": outcome, "detail": detail,
                              "seconds": round(time.monotonic() - start, 3)}) + "\n")


def _limit_worker() -> None:  # runs in the child between fork and exec
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    hard = resource.getrlimit(resource.RLIMIT_STACK)[1]
    soft = STACK_LIMIT if hard == resource.RLIM_INFINITY else min(STACK_LIMIT, hard)
    resource.setrlimit(resource.RLIMIT_STACK, (soft, hard))
    try:  # die with the parent (Linux); the wall-time limit covers the rest
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _death(returncode: int) -> str:
    if returncode < 0:
        return f"worker killed by {signal.Signals(-returncode).name}"
    return f"worker exited with status {returncode}"


def run_cases(entries: list[dict], folder: Path, timeout: float = CASE_TIMEOUT,
              ) -> tuple[dict[int, dict], int]:
    """Results by case number (``outcome``, ``detail``) and the number of workers started."""
    results: dict[int, dict] = {}
    queue = list(entries)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    workers = 0
    while queue:
        workers += 1
        manifest = folder / f"manifest_{workers}.jsonl"
        manifest.write_text("".join(json.dumps(e) + "\n" for e in queue))
        stderr_path = folder / f"stderr_{workers}.txt"
        with open(stderr_path, "wb") as stderr:
            proc = subprocess.Popen([sys.executable, __file__, "--worker", str(manifest)],
                                    stdout=subprocess.PIPE, stderr=stderr, stdin=subprocess.DEVNULL,
                                    env=env, cwd=ROOT, preexec_fn=_limit_worker)
        failure = None
        try:
            with selectors.DefaultSelector() as sel:
                sel.register(proc.stdout, selectors.EVENT_READ)
                buf = b""
                while queue and failure is None:
                    if not sel.select(timeout):
                        failure = f"no answer within {timeout:g} s (hang)"
                        break
                    chunk = os.read(proc.stdout.fileno(), 1 << 16)
                    if not chunk:
                        failure = _death(proc.wait(timeout=30))
                        break
                    buf += chunk
                    *lines, buf = buf.split(b"\n")
                    for line in lines:
                        answer = json.loads(line)
                        assert answer["case"] == queue[0]["case"], (answer, queue[0])
                        results[queue.pop(0)["case"]] = answer
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.wait(timeout=30)
            proc.stdout.close()
        if failure is not None and queue:
            tail = stderr_path.read_bytes()[-400:].decode("utf-8", "replace").strip()
            entry = queue.pop(0)
            results[entry["case"]] = {"case": entry["case"], "outcome": "bad",
                                      "detail": f"{failure}; stderr tail: {tail!r}"}
    return results, workers


# --------------------------------------------------------------------------------------------
# Tests
# --------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_harness_catches_crash_hang_memory_and_exceptions(tmp_path):
    """The harness itself can fail: a segfault, a hang, a MemoryError and a bare exception in
    the worker are each reported as failures of that case, and the cases after them still
    run (in a new worker)."""
    good = str(ROOT / "urdf" / "planar_2link_a.urdf")
    entries = [{"case": 0, "path": good}, {"case": 1, "canary": "segv"},
               {"case": 2, "path": good}, {"case": 3, "canary": "hang"},
               {"case": 4, "canary": "memory"}, {"case": 5, "canary": "raise"},
               {"case": 6, "path": good}]
    # 5 s: enough for a worker to start (~1 s) on a loaded machine, short enough for a test.
    results, workers = run_cases(entries, tmp_path, timeout=5.0)
    outcomes = {n: (r["outcome"], r["detail"]) for n, r in results.items()}
    assert [outcomes[n][0] for n in range(7)] == ["model", "bad", "model", "bad", "bad", "bad",
                                                  "model"], outcomes
    assert "SIGSEGV" in outcomes[1][1]
    assert "hang" in outcomes[3][1]
    assert outcomes[4][1].startswith("MemoryError")
    assert outcomes[5][1] == "ValueError: canary"
    assert workers == 3  # restarted after the segfault and after the hang


@pytest.mark.slow
def test_fuzz_urdf_mutants(tmp_path):
    """Every mutant is refused with a CoopreachError or loads into a usable model."""
    only = os.environ.get("COOPREACH_FUZZ_ONLY")
    numbers = [int(n) for n in only.split(",")] if only else range(FUZZ_CASES)
    sources = {name: path.read_text() for name, path in source_files().items()}
    mutants = tmp_path / "mutants"
    mutants.mkdir()
    start = time.monotonic()
    cases = {n: make_case(n, sources, mutants) for n in numbers}
    generated = time.monotonic() - start
    start = time.monotonic()
    results, workers = run_cases(
        [{"case": n, "path": str(c.path), "options": c.options} for n, c in cases.items()],
        tmp_path)
    elapsed = time.monotonic() - start
    bad = [n for n in cases if results[n]["outcome"] == "bad"]
    kept = tmp_path / "failing"
    kept.mkdir()
    for n in bad:
        if cases[n].path.stat().st_size < (1 << 20):
            shutil.copy(cases[n].path, kept)
        else:  # huge mutants are regenerated by the replay command instead
            (kept / f"{cases[n].path.name}.too-large").touch()
    report = "\n".join(f"{cases[n].describe()}\n    -> {results[n]['detail']}" for n in bad)
    counts = {k: sum(r["outcome"] == k for r in results.values())
              for k in ("model", "refused", "bad")}
    slowest = sorted(results.values(), key=lambda r: -r.get("seconds", 0))[:3]
    print(f"{len(cases)} mutants generated in {generated:.1f} s, loaded in {elapsed:.1f} s "
          f"with {workers} worker(s): {counts}; slowest: "
          + ", ".join(f"case {r['case']} {r.get('seconds')} s" for r in slowest))
    assert not bad, (f"{len(bad)} of {len(cases)} mutants were neither refused with a "
                     f"CoopreachError nor loaded into a usable model (files in {kept}):\n"
                     + report)
    # Both branches are exercised: some mutants load, most are refused.
    if not only:
        assert counts["model"] > 0 and counts["refused"] > 0, counts


if __name__ == "__main__" and sys.argv[1:2] == ["--worker"]:
    worker(sys.argv[2])
