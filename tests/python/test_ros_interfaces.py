"""The radar_msgs interface package passes ROS 2's own tools (issue: rosidl and package.xml):
every .msg parses with rosidl's parser, converts to .idl and the .idl parses, and package.xml
validates with catkin_pkg — run by the system Python that has Debian's python3-rosidl,
python3-empy and python3-catkin-pkg (scripts/setup installs them). A broken copy of the
package must fail, naming what is wrong.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CHECK = ROOT / "scripts" / "lib" / "check_interfaces.py"
SYSTEM_PYTHON = "/usr/bin/python3"


def check(package: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [SYSTEM_PYTHON, str(CHECK), str(package)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_radar_msgs_passes_rosidl_and_catkin_pkg() -> None:
    r = check(ROOT / "msgs" / "radar_msgs")
    assert r.returncode == 0, r.stderr
    assert "package.xml valid" in r.stdout
    n = len(list((ROOT / "msgs" / "radar_msgs" / "msg").glob("*.msg")))
    assert f"{n} .msg files parse and convert to .idl" in r.stdout


def test_a_broken_interface_package_is_named(tmp_path: Path) -> None:
    bad = tmp_path / "radar_msgs"
    shutil.copytree(ROOT / "msgs" / "radar_msgs", bad)
    with (bad / "msg" / "Command.msg").open("a") as f:
        f.write("float64 Bad-Name\n")
    xml = (bad / "package.xml").read_text()
    (bad / "package.xml").write_text(
        xml.replace("<member_of_group>rosidl_interface_packages</member_of_group>", "")
    )
    r = check(bad)
    assert r.returncode == 1
    assert "msg/Command.msg" in r.stderr and "invalid field name" in r.stderr, r.stderr
    assert "member_of_group rosidl_interface_packages" in r.stderr, r.stderr
