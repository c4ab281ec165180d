"""The package's dependencies stay declared: every import of the code has a rosdep key in package.xml (what
``rosdep install --from-paths src --ignore-src -y`` installs on a real ROS install) and a pin in requirements.txt
(what the venv installs), through the checked-in table test/dependency_keys.yaml (keys checked against
ros/rosdistro at the commit its header names). No network."""

from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
TABLE = yaml.safe_load((Path(__file__).parent / "dependency_keys.yaml").read_text())
RUNTIME = {**TABLE["imports"], **TABLE["not_imported"]}
OPTIONAL = TABLE["optional"]  # extras (requirements-ray.txt ...): neither package.xml nor requirements.txt
# this repository's own modules: the package and every helper module beside the tests and benchmarks
LOCAL = {"asv_sampling"} | {p.stem for folder in ("test", "benchmarks") for p in (ROOT / folder).glob("*.py")}


def third_party_imports(*folders: str) -> dict[str, set[str]]:
    """Top-level names of every absolute import under ``folders`` that is neither stdlib nor this repository's,
    mapped to the files importing them (imports inside functions included: they run too)."""
    found: dict[str, set[str]] = {}
    for folder in folders:
        for path in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    top = name.split(".")[0]
                    if top not in sys.stdlib_module_names and top not in LOCAL and not top.startswith("test_"):
                        found.setdefault(top, set()).add(str(path.relative_to(ROOT)))
    return found


def declared(kind: str) -> list[str]:
    """package.xml's keys of ``kind`` (exec_depend, test_depend, ...), ``depend`` counting as both."""
    root = ET.parse(ROOT / "package.xml").getroot()
    return [e.text.strip() for e in root if e.tag in (kind, "depend") and e.text]


def pins(file: str = "requirements.txt") -> dict[str, str]:
    """A requirements file: normalised distribution name -> the exact version pinned."""
    out = {}
    for line in (ROOT / file).read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            m = re.fullmatch(r"([A-Za-z0-9._-]+)==([A-Za-z0-9.+!-]+)", line)
            assert m, f"{file}: {line!r} is not pinned as NAME==VERSION"
            out[_norm(m[1])] = m[2]
    return out


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def test_every_import_of_the_code_is_declared_in_package_xml():
    imports = third_party_imports("asv_sampling", "launch")
    assert {"rclpy", "numpy", "pymavlink", "rosbags", "launch_ros", "diagnostic_msgs"} <= set(imports)  # it sees
    imports = {name: files for name, files in imports.items() if "requirements" not in OPTIONAL.get(name, {})}
    missing = {name: sorted(files) for name, files in imports.items() if name not in TABLE["imports"]}
    assert not missing, f"imported but not in test/dependency_keys.yaml (add its rosdep key and pin): {missing}"
    exec_deps = set(declared("exec_depend"))
    undeclared = {name: TABLE["imports"][name]["rosdep"] for name in imports
                  if TABLE["imports"][name]["rosdep"] not in exec_deps}
    assert not undeclared, f"imported but not an <exec_depend> of package.xml: {undeclared}"


def test_the_tests_and_benchmarks_import_only_declared_packages():
    imports = third_party_imports("test", "benchmarks")
    known = set(TABLE["imports"]) | set(TABLE["test"]) | set(OPTIONAL)
    assert not {n: sorted(f) for n, f in imports.items() if n not in known}
    assert {TABLE["test"][n]["rosdep"] for n in TABLE["test"]} <= set(declared("test_depend"))


def test_every_key_of_package_xml_is_a_checked_rosdep_key():
    exec_keys = {v["rosdep"] for v in RUNTIME.values()}
    test_keys = {v["rosdep"] for v in TABLE["test"].values()}
    for kind, known in (("exec_depend", exec_keys), ("test_depend", test_keys)):
        keys = declared(kind)
        assert len(keys) == len(set(keys)), f"package.xml: a {kind} is repeated: {keys}"
        unknown = sorted(set(keys) - known)
        assert not unknown, (f"package.xml {kind} {unknown}: not in test/dependency_keys.yaml, whose keys were "
                             "checked against ros/rosdistro (rosdep/*.yaml, jazzy/distribution.yaml)")
    assert "python3-pymavlink" not in declared("exec_depend")  # not a rosdep key (issue 16)
    other = {e.tag for e in ET.parse(ROOT / "package.xml").getroot() if e.tag.endswith("depend")}
    assert other <= {"exec_depend", "test_depend"}, other  # build/buildtool deps would need the table too


def test_every_runtime_import_is_pinned_in_requirements():
    """Except the ROS launch packages, which have no PyPI wheels (a ROS install has them; see the table)."""
    pinned = pins()
    no_wheel = sorted(name for name, v in {**RUNTIME, **TABLE["test"]}.items() if v["pypi"] is None)
    assert no_wheel == ["launch", "launch_ros", "ros2launch"], no_wheel
    unpinned = {name: v["pypi"] for name, v in {**RUNTIME, **TABLE["test"]}.items()
                if v["pypi"] is not None and _norm(v["pypi"]) not in pinned}
    assert not unpinned, f"imported but not pinned (NAME==VERSION) in requirements.txt: {unpinned}"
    ros = {n: v for n, v in pinned.items() if n.startswith("ros-")}
    assert ros["ros-rclpy"].startswith("7.1.") and ros["ros-std-msgs"].startswith("5.3.")  # Jazzy, not Kilted


def test_optional_extras_are_pinned_in_their_own_file_and_nowhere_else():
    """An extra (ray) stays out of the default install: pinned exactly in its requirements file, not in
    requirements.txt or package.xml, and every pin there agrees with requirements.txt where both pin a name."""
    base = pins()
    for name, v in OPTIONAL.items():
        if "requirements" not in v:  # a benchmark's comparison, never installed by us
            continue
        extra = pins(v["requirements"])
        assert _norm(v["pypi"]) in extra, f"{name}: not pinned in {v['requirements']}"
        assert _norm(v["pypi"]) not in base, f"{name} is an optional extra but pinned in requirements.txt"
        clash = {n: (ver, base[n]) for n, ver in extra.items() if n in base and base[n] != ver}
        assert not clash, f"{v['requirements']} pins differ from requirements.txt: {clash}"
    keys = set(declared("exec_depend")) | set(declared("test_depend"))
    assert not {n for n, v in OPTIONAL.items() if "requirements" in v and (n in keys or f"python3-{n}" in keys)}
