#!/usr/bin/python3
"""Checks the radar_msgs interface package with ROS 2's own tools, as colcon would on a ROS 2
machine: every .msg parses with rosidl's parser (rosidl_adapter), converts to .idl with
rosidl's converter and the .idl parses with rosidl_parser; package.xml parses and validates
with catkin_pkg (format 3, the build type and the rosidl dependencies an interface package
needs). Run it with the system Python that has Debian's python3-rosidl and
python3-catkin-pkg (scripts/setup installs them). Exits 1 naming every failure.

Usage: scripts/lib/check_interfaces.py [PACKAGE_DIR]   (default msgs/radar_msgs)
"""

import pathlib
import sys
import tempfile

from catkin_pkg.package import parse_package
from rosidl_adapter.msg import convert_msg_to_idl
from rosidl_adapter.parser import parse_message_file
from rosidl_parser.parser import parse_idl_file
from rosidl_parser.definition import IdlLocator, Message

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main() -> int:
    pkg_dir = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "msgs" / "radar_msgs"
    failures = []
    package = None
    try:
        package = parse_package(str(pkg_dir / "package.xml"))
        package.validate()
        depends = {d.name for d in package.build_depends + package.exec_depends + package.buildtool_depends}
        groups = {g.name for g in package.member_of_groups}
        build_type = package.get_build_type()
        if build_type != "ament_cmake":
            failures.append(f"package.xml: build_type is {build_type!r}, not 'ament_cmake'")
        if "rosidl_interface_packages" not in groups:
            failures.append("package.xml: not a member_of_group rosidl_interface_packages")
        for need in ("rosidl_default_generators", "rosidl_default_runtime"):
            if need not in depends:
                failures.append(f"package.xml: does not depend on {need}")
    except Exception as e:  # noqa: BLE001 - report whatever the tool says
        failures.append(f"package.xml: {e}")
    name = package.name if package is not None else pkg_dir.name
    msgs = sorted((pkg_dir / "msg").glob("*.msg"))
    if not msgs:
        failures.append(f"{pkg_dir / 'msg'}: no .msg files")
    with tempfile.TemporaryDirectory() as tmp:
        for msg in msgs:
            rel = msg.relative_to(pkg_dir)
            try:
                spec = parse_message_file(name, str(msg))
                # (The converter reports each file on stdout.)
                idl = convert_msg_to_idl(pkg_dir, name, rel, pathlib.Path(tmp))
                parsed = parse_idl_file(IdlLocator(pathlib.Path(tmp), idl.relative_to(tmp)))
                fields = [f.name for f in spec.fields]
                (message,) = parsed.content.get_elements_of_type(Message)
                members = [m.name for m in message.structure.members]
                if fields != members:
                    failures.append(f"{rel}: .msg fields {fields} but .idl members {members}")
            except Exception as e:  # noqa: BLE001
                failures.append(f"{rel}: {type(e).__name__}: {e}")
    for f in failures:
        print(f"check_interfaces: {f}", file=sys.stderr)
    if failures:
        return 1
    print(f"check_interfaces: {name}: package.xml valid, {len(msgs)} .msg files parse and convert to .idl")
    return 0


if __name__ == "__main__":
    sys.exit(main())
