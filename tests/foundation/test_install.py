"""The venv is a ROS 2 prefix: the ament index lists our packages and `ros2 run` finds each executable."""

import configparser
import os
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from adroit_msgs_py import names

REPO = Path(__file__).resolve().parents[2]
VENV = Path(sys.prefix)
PACKAGES = ("adroit_msgs_py", "adroit_sim_node", "adroit_policy_node", "adroit_learner_node")
INTERFACES = "adroit_interfaces"
"""The ament_cmake package of the graph's own interfaces (rosidl-generated)."""


def test_ament_index_lists_every_package_with_its_executables(monkeypatch):
    from ament_index_python.packages import get_package_prefix, get_package_share_directory, get_packages_with_prefixes

    monkeypatch.setenv("AMENT_PREFIX_PATH", str(VENV))
    found = get_packages_with_prefixes()
    for pkg in PACKAGES:
        assert Path(found[pkg]) == VENV
        assert (Path(get_package_share_directory(pkg)) / "package.xml").is_file()
    for pkg, executables in names.EXECUTABLES.items():
        for exe in executables:
            path = Path(get_package_prefix(pkg)) / "lib" / pkg / exe
            assert path.is_file() and os.access(path, os.X_OK), path


@pytest.mark.parametrize("pkg", PACKAGES)
def test_each_package_is_a_real_ament_python_package(pkg):
    root = REPO / "src" / pkg
    xml = ET.parse(root / "package.xml").getroot()
    assert xml.get("format") == "3" and xml.findtext("name") == pkg
    assert xml.find("export/build_type").text == "ament_python"
    deps = {d.text for d in xml.findall("exec_depend")}
    if pkg != "adroit_msgs_py":
        assert {"adroit_msgs_py", "rclpy"} <= deps
    cfg = configparser.ConfigParser()
    cfg.read(root / "setup.cfg")
    assert cfg["develop"]["script_dir"] == f"$base/lib/{pkg}"
    assert cfg["install"]["install_scripts"] == f"$base/lib/{pkg}"
    assert (root / "resource" / pkg).is_file()
    assert (REPO / "ros_ws" / "src" / pkg).resolve() == root.resolve()


def test_the_interfaces_package_is_built_into_the_venv_prefix(monkeypatch):
    """make setup generates adroit_interfaces with rosidl: ament-indexed, importable, and its
    action's definition installed where `ros2 interface show` reads it."""
    from ament_index_python.packages import get_package_share_directory, get_packages_with_prefixes

    monkeypatch.setenv("AMENT_PREFIX_PATH", str(VENV))
    assert Path(get_packages_with_prefixes()[INTERFACES]) == VENV
    share = Path(get_package_share_directory(INTERFACES))
    assert (share / "action" / "RunEpisode.action").read_text() == \
        (REPO / "src" / INTERFACES / "action" / "RunEpisode.action").read_text()
    xml = ET.parse(REPO / "src" / INTERFACES / "package.xml").getroot()
    assert xml.find("export/build_type").text == "ament_cmake"
    assert xml.findtext("member_of_group") == "rosidl_interface_packages"
    from adroit_interfaces.action import RunEpisode

    assert RunEpisode.Goal().policy_version == 0 and RunEpisode.Result().fault == ""
    assert (REPO / "ros_ws" / "src" / INTERFACES).resolve() == (REPO / "src" / INTERFACES).resolve()


def test_executables_import_their_entry_points():
    """Every lib/<pkg>/<exe> names a module and function that exist (no dangling entry point)."""
    for pkg, executables in names.EXECUTABLES.items():
        for exe in executables:
            text = (VENV / "lib" / pkg / exe).read_text()
            line = next(l for l in text.splitlines() if l.startswith("from "))
            module, func = line.split()[1], line.split()[3]
            code = f"import {module} as m; assert callable(m.{func})"
            subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_colcon_builds_the_workspace():
    """What a system-ROS user does: `cd ros_ws && colcon build` (here into a scratch directory)."""
    colcon = VENV / "bin" / "colcon"
    with tempfile.TemporaryDirectory() as tmp:
        result = subprocess.run(
            [str(colcon), "--log-base", f"{tmp}/log", "build", "--base-paths", "src",
             "--build-base", f"{tmp}/build", "--install-base", f"{tmp}/install"],
            cwd=REPO / "ros_ws", capture_output=True, text=True, timeout=300,
        )
        assert result.returncode == 0, result.stdout + result.stderr
        assert "5 packages finished" in result.stdout
        for pkg, executables in names.EXECUTABLES.items():
            for exe in executables:
                assert (Path(tmp) / "install" / pkg / "lib" / pkg / exe).is_file()
            marker = Path(tmp) / "install" / pkg / "share" / "ament_index" / "resource_index" / "packages" / pkg
            assert marker.is_file()
        assert list((Path(tmp) / "install" / INTERFACES / "lib").glob("python3*/site-packages/adroit_interfaces/action"))
