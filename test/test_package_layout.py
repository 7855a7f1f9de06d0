"""nao_gpdm installs as a correct ament_python package, and pip gives the same executables.

The colcon checks run ``setup.py`` the way colcon-core's ``PythonBuildTask`` does for an
ament_python package (``egg_info --egg-base <build> build --build-base <build>/build
install --prefix <install> --record <build>/install.log
--single-version-externally-managed``, run in the source directory with the install's
site-packages on PYTHONPATH), on a copy of the sources in a temporary directory, and then
look at the result the way ``ros2 run`` and the ament index would. They need no colcon:
on a ROS machine it is the system's setuptools that runs setup.py. test_colcon.py runs the
real ``colcon build`` and ``colcon build --symlink-install``.
"""

from __future__ import annotations

import ast
import importlib.metadata
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "nao_gpdm"
EXECUTABLES = ("nao-gpdm", "recorder", "player")
# Everything setup.py reads; only these are copied, so the build never touches the work tree.
PACKAGE_SOURCES = ("setup.py", "setup.cfg", "package.xml", "resource", PACKAGE, "nodes", "config")
RUNTIME_DEPEND_TAGS = ("depend", "exec_depend")
SETUP_TIMEOUT_S = 180


@dataclass(frozen=True)
class Install:
    source: Path
    build: Path
    prefix: Path
    site_packages: Path


def _site_packages(prefix: Path) -> Path:
    # colcon asks distutils' get_python_lib(prefix=...): the posix_prefix purelib.
    return Path(
        sysconfig.get_path(
            "purelib", "posix_prefix", vars={"base": str(prefix), "platbase": str(prefix)}
        )
    )


def _copy_sources(destination: Path) -> None:
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in PACKAGE_SOURCES:
        origin = REPO_ROOT / name
        if origin.is_dir():
            shutil.copytree(origin, destination / name, ignore=ignore)
        elif origin.is_file():
            shutil.copy2(origin, destination / name)


def _tree(root: Path) -> set[Path]:
    return {p.relative_to(root) for p in root.rglob("*") if "__pycache__" not in p.parts}


def _run(cmd: list[str], cwd: Path, *pythonpath: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [*map(str, pythonpath), *filter(None, [env.get("PYTHONPATH")])]
    )
    return subprocess.run(
        cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=SETUP_TIMEOUT_S
    )


def _workspace(root: Path) -> Install:
    install = Install(
        source=root / "src" / PACKAGE,
        build=root / "build" / PACKAGE,
        prefix=root / "install" / PACKAGE,
        site_packages=_site_packages(root / "install" / PACKAGE),
    )
    install.source.mkdir(parents=True)
    install.build.mkdir(parents=True)
    install.site_packages.mkdir(parents=True)
    return install


@pytest.fixture(scope="module")
def colcon_install() -> Iterator[Install]:
    with tempfile.TemporaryDirectory(prefix="nao_gpdm_colcon_") as tmp:
        install = _workspace(Path(tmp))
        _copy_sources(install.source)
        source_files = _tree(install.source)
        cmd = [
            sys.executable,
            "setup.py",
            "egg_info",
            "--egg-base",
            os.path.relpath(install.build, install.source),
            "build",
            "--build-base",
            str(install.build / "build"),
            "install",
            "--prefix",
            str(install.prefix),
            "--record",
            str(install.build / "install.log"),
            "--single-version-externally-managed",
        ]
        done = _run(cmd, install.source, install.site_packages)
        assert done.returncode == 0, f"colcon-style install failed:\n{done.stdout}\n{done.stderr}"
        # colcon keeps the source space clean; setup.py must not write next to itself.
        assert _tree(install.source) == source_files
        yield install


def _manifest(path: Path) -> ElementTree.Element:
    return ElementTree.parse(path).getroot()


def _runtime_depends(manifest: ElementTree.Element) -> set[str]:
    return {(e.text or "").strip() for tag in RUNTIME_DEPEND_TAGS for e in manifest.iter(tag)}


def imported_top_level_modules(source: str) -> set[str]:
    """Top-level names of every absolute import in ``source``, also those inside functions."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name.partition(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.partition(".")[0])
    return names


def ament_packages() -> set[str]:
    """Names registered in the ament index of this environment (and AMENT_PREFIX_PATH)."""
    prefixes = [
        sys.prefix,
        *filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)),
    ]
    names: set[str] = set()
    for prefix in prefixes:
        index = Path(prefix) / "share" / "ament_index" / "resource_index" / "packages"
        if index.is_dir():
            names.update(p.name for p in index.iterdir())
    return names


def test_ament_index_marker_is_installed(colcon_install: Install) -> None:
    marker = colcon_install.prefix / "share/ament_index/resource_index/packages" / PACKAGE
    assert marker.is_file()


def test_manifest_is_installed_and_is_format_3_ament_python(colcon_install: Install) -> None:
    installed = colcon_install.prefix / "share" / PACKAGE / "package.xml"
    assert installed.read_bytes() == (REPO_ROOT / "package.xml").read_bytes()
    manifest = _manifest(installed)
    assert manifest.tag == "package"
    assert manifest.get("format") == "3"
    assert manifest.findtext("name") == PACKAGE
    assert manifest.findtext("export/build_type") == "ament_python"
    assert manifest.findtext("license") == "Apache-2.0"


def test_executables_are_where_ros2_run_looks(colcon_install: Install) -> None:
    for name in EXECUTABLES:
        script = colcon_install.prefix / "lib" / PACKAGE / name
        assert script.is_file(), f"{script} missing"
        assert os.access(script, os.X_OK), f"{script} is not executable"
        interpreter = script.read_text().splitlines()[0].removeprefix("#!").split()[0]
        assert Path(interpreter).exists(), f"{script} runs a missing {interpreter}"
        # A script in bin/ would not be found by `ros2 run nao_gpdm <name>`.
        assert not (colcon_install.prefix / "bin" / name).exists()


def test_nodes_directory_is_installed_as_the_nodes_subpackage(colcon_install: Install) -> None:
    installed = colcon_install.site_packages / PACKAGE / "nodes"
    assert (installed / "__init__.py").is_file()
    for module in (REPO_ROOT / "nodes").glob("*.py"):
        assert (installed / module.name).is_file(), f"{module.name} not installed"
    # The installed copy imports as nao_gpdm.nodes on its own, outside the work tree.
    probe = (
        "import nao_gpdm.nodes, nao_gpdm.cli; print(nao_gpdm.nodes.__file__, nao_gpdm.cli.__file__)"
    )
    done = _run([sys.executable, "-c", probe], colcon_install.build, colcon_install.site_packages)
    assert done.returncode == 0, done.stderr
    for imported in done.stdout.split():
        assert Path(imported).is_relative_to(colcon_install.site_packages), imported


def test_nodes_subpackage_is_the_top_level_nodes_directory() -> None:
    # A relative symlink, so that every install route (setup.py build, develop, pip's
    # editable finder) sees an ordinary subpackage without a package_dir mapping.
    link = REPO_ROOT / PACKAGE / "nodes"
    assert link.is_symlink() and os.readlink(link) == "../nodes"
    assert link.resolve() == (REPO_ROOT / "nodes").resolve()


def _installed_console_scripts(install: Install) -> dict[str, str]:
    (dist,) = importlib.metadata.distributions(name=PACKAGE, path=[str(install.site_packages)])
    return {ep.name: ep.value for ep in dist.entry_points.select(group="console_scripts")}


def test_console_scripts_point_at_installed_modules(colcon_install: Install) -> None:
    scripts = _installed_console_scripts(colcon_install)
    assert scripts["nao-gpdm"] == "nao_gpdm.cli:main"
    for name in EXECUTABLES[1:]:
        assert scripts[name] == f"nao_gpdm.nodes.{name}:main"
    for name, target in scripts.items():
        module = target.partition(":")[0].split(".")
        installed = colcon_install.site_packages.joinpath(*module).with_suffix(".py")
        assert installed.is_file(), f"executable {name!r} runs {target}, which is not installed"


def test_every_node_with_main_has_an_executable(colcon_install: Install) -> None:
    scripts = _installed_console_scripts(colcon_install)
    for module in sorted((REPO_ROOT / "nodes").glob("*.py")):
        tree = ast.parse(module.read_text())
        if any(isinstance(node, ast.FunctionDef) and node.name == "main" for node in tree.body):
            expected = f"nao_gpdm.nodes.{module.stem}:main"
            assert scripts.get(module.stem) == expected, f"add {module.stem!r} to NODE_EXECUTABLES"


def test_import_scan_finds_absolute_imports_only() -> None:
    source = (
        "import sensor_msgs.msg as msgs\n"
        "from rclpy.node import Node\n"
        "from . import sibling\n"
        "import os, numpy\n"
        "def main():\n"
        "    from std_msgs.msg import Header\n"
    )
    assert imported_top_level_modules(source) == {"sensor_msgs", "rclpy", "os", "numpy", "std_msgs"}


def test_manifest_declares_every_ros_package_the_code_imports() -> None:
    ros_packages = ament_packages()
    assert {"rclpy", "sensor_msgs"} <= ros_packages, (
        "no ament index with rclpy found: install the 'ros' extra (make venv)"
    )
    declared = _runtime_depends(_manifest(REPO_ROOT / "package.xml"))
    modules = sorted([*(REPO_ROOT / "nodes").rglob("*.py"), *(REPO_ROOT / PACKAGE).rglob("*.py")])
    for module in modules:
        imported = imported_top_level_modules(module.read_text()) & ros_packages
        missing = imported - declared - {PACKAGE}
        where = module.relative_to(REPO_ROOT)
        assert not missing, f"{where} imports {sorted(missing)}, not declared in package.xml"


def test_versions_agree() -> None:
    # Read, not imported: the check must not depend on which nao_gpdm is importable.
    tree = ast.parse((REPO_ROOT / PACKAGE / "__init__.py").read_text())
    versions = [
        ast.literal_eval(node.value)
        for node in tree.body
        if isinstance(node, ast.Assign)
        and any(isinstance(t, ast.Name) and t.id == "__version__" for t in node.targets)
    ]
    assert versions == [_manifest(REPO_ROOT / "package.xml").findtext("version")]


def test_pip_install_puts_executables_in_the_environment_bin() -> None:
    try:
        dist = importlib.metadata.distribution(PACKAGE)
    except importlib.metadata.PackageNotFoundError:
        if os.environ.get("CI"):
            pytest.fail("nao_gpdm is not pip-installed; `make test` installs it with make venv")
        pytest.skip("nao_gpdm is not pip-installed in this environment (make venv does it)")
    scripts_dir = Path(sysconfig.get_path("scripts"))
    declared = {ep.name for ep in dist.entry_points.select(group="console_scripts")}
    assert set(EXECUTABLES) <= declared
    for name in EXECUTABLES:
        script = scripts_dir / name
        assert script.is_file() and os.access(script, os.X_OK), f"{script} missing"
        # setup.cfg's colcon directories must not capture pip's scripts.
        assert not (Path(sys.prefix) / "lib" / PACKAGE / name).exists()
