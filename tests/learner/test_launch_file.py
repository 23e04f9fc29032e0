"""The launch files for system-ROS users parse, and everything they name exists.

`launch` is not installable here, so this checks it statically: the XML parses,
each node's package and executable are in the ament index, and each parameter
it sets is one that node declares (the nodes are instantiated to ask them).
"""

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
LAUNCH_DIR = REPO / "src" / "adroit_learner_node" / "launch"
NODE_CLASSES = {
    ("adroit_sim_node", "sim"): ("adroit_sim_node.sim_node", "SimNode"),
    ("adroit_policy_node", "policy"): ("adroit_policy_node.policy_node", "PolicyNode"),
    ("adroit_policy_node", "teleop"): ("adroit_policy_node.teleop_node", "TeleopNode"),
    ("adroit_learner_node", "learner"): ("adroit_learner_node.learner_node", "LearnerNode"),
    ("adroit_learner_node", "operator"): ("adroit_learner_node.demo.operator_node", "OperatorNode"),
}


def declared_parameters(package: str, executable: str) -> set[str]:
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        import importlib

        module, name = NODE_CLASSES[(package, executable)]
        cls = getattr(importlib.import_module(module), name)
        node = cls(context=context)
        try:
            return set(node._parameters)
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize("launch_file, graph", [
    ("learn.launch.xml", {("adroit_sim_node", "sim"), ("adroit_policy_node", "policy"), ("adroit_learner_node", "learner")}),
    ("demo.launch.xml", {("adroit_sim_node", "sim"), ("adroit_policy_node", "teleop"), ("adroit_learner_node", "operator")}),
])
def test_launch_file_names_real_packages_executables_and_parameters(launch_file, graph):
    from ament_index_python.packages import get_package_prefix

    path = LAUNCH_DIR / launch_file
    root = ET.parse(path).getroot()
    assert root.tag == "launch"
    args = {a.get("name"): a.get("default") for a in root.findall("arg")}
    nodes = root.findall(".//node")
    assert {(n.get("pkg"), n.get("exec")) for n in nodes} == graph
    for node in nodes:
        exe = Path(get_package_prefix(node.get("pkg"))) / "lib" / node.get("pkg") / node.get("exec")
        assert exe.is_file(), exe
        declared = declared_parameters(node.get("pkg"), node.get("exec"))
        for param in node.findall("param"):
            assert param.get("name") in declared, f"{node.get('exec')}: {param.get('name')} is not declared"
            value = param.get("value")
            if value.startswith("$(var "):
                assert value[6:-1] in args, f"undefined launch argument {value}"
    installed = Path(get_package_prefix("adroit_learner_node")) / "share" / "adroit_learner_node" / "launch"
    assert (installed / launch_file).is_file()
