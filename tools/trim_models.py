"""Write the trimmed Panda and UR5 models shipped in src/zonoftc/robots/models/ (run once).

Input: the URDFs of example-robot-data 6.0.0 (PyPI wheel), fetched with
``pip download example-robot-data==6.0.0 --no-deps -d /tmp/erd`` and unpacked with
``cd /tmp/erd && unzip example_robot_data-6.0.0-0-py3-none-any.whl``. Usage::

    python tools/trim_models.py /tmp/erd/cmeel.prefix/share/example-robot-data/robots

What is kept: links with their inertials, joints with origins, axes and limits. What is removed:
visual and collision geometry (package:// meshes that MuJoCo cannot resolve), transmissions,
gazebo tags and <dynamics> (friction and damping are the robot interface's documented
assumptions, docs/robots.md). The Panda's two finger joints are locked (made fixed at their
closed position q = 0), so their masses stay in the hand's inertia.
"""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from pathlib import Path

HEADERS = {
    "panda": (
        "Franka Emika Panda (7 revolute joints), trimmed by tools/trim_models.py from\n"
        "example-robot-data 6.0.0, robots/panda_description/urdf/panda.urdf, itself generated\n"
        "from franka_ros/franka_description (panda.urdf.xacro), Apache License 2.0\n"
        "(Copyright Franka Emika GmbH; example-robot-data: BSD 2-Clause, LAAS-CNRS,\n"
        "University of Edinburgh, INRIA). Changes: visual/collision meshes, transmissions and\n"
        "<dynamics> removed; finger joints panda_finger_joint1/2 locked (fixed, closed).\n"
        "Rotor inertia and friction are not in this file: see docs/robots.md."
    ),
    "ur5": (
        "Universal Robots UR5 (6 revolute joints), trimmed by tools/trim_models.py from\n"
        "example-robot-data 6.0.0, robots/ur_description/urdf/ur5_robot.urdf, itself from\n"
        "ros-industrial/universal_robot (ur_description, kinetic-devel), BSD licence\n"
        "(example-robot-data: BSD 2-Clause, LAAS-CNRS, University of Edinburgh, INRIA).\n"
        "Changes: visual/collision meshes, transmissions, gazebo tags and <dynamics> removed.\n"
        "Rotor inertia and friction are not in this file: see docs/robots.md."
    ),
}
SOURCES = {
    "panda": "panda_description/urdf/panda.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
}
DROP_CHILDREN = {"visual", "collision"}
DROP_TOP = {"transmission", "gazebo"}


def trim(src: Path, name: str) -> str:
    root = ET.parse(src).getroot()
    for child in list(root):
        if child.tag in DROP_TOP:
            root.remove(child)
    for link in root.iter("link"):
        for child in list(link):
            if child.tag in DROP_CHILDREN:
                link.remove(child)
    for joint in root.iter("joint"):
        for child in list(joint):
            if child.tag == "dynamics":
                joint.remove(child)
        if name == "panda" and joint.get("name", "").startswith("panda_finger_joint"):
            joint.set("type", "fixed")
            for child in list(joint):
                if child.tag in ("axis", "limit"):
                    joint.remove(child)
    ET.indent(root, space="  ")
    body = ET.tostring(root, encoding="unicode")
    return f'<?xml version="1.0"?>\n<!--\n{HEADERS[name]}\n-->\n{body}\n'


def main(base: str) -> None:
    out = Path(__file__).resolve().parents[1] / "src" / "zonoftc" / "robots" / "models"
    for name, rel in SOURCES.items():
        text = trim(Path(base) / rel, name)
        (out / f"{name}.urdf").write_text(text)
        print(f"wrote {out / (name + '.urdf')}: {len(text)} characters")


if __name__ == "__main__":
    main(sys.argv[1])
