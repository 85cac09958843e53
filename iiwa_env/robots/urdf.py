"""URDFs whose meshes are `package://` URIs, made loadable by PyBullet.

PyBullet looks for a mesh only under the URDF's own folder, so `package://<pkg>/...` URIs (the ROS
convention, which Pinocchio resolves from package directories) do not load there. `resolved_urdf`
writes a copy of a URDF with every such URI replaced by the absolute path of the file it names,
found under the given package roots, into a per-user cache, and returns its path. Both PyBullet and
Pinocchio then load that one copy. Nothing of the packages is copied: only the URDF text.

`UrdfEdits` are the few changes a vendor's URDF needs before both engines agree on it: a gripper's
joints locked (made fixed), and links without an `<inertial>` given an explicit massless one (PyBullet
gives such a link 1 kg, Pinocchio 0).
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

PACKAGE_URI = re.compile(r'filename="package://([^"]+)"')
CACHE_ENV = "IIWA_REACH_CACHE"
"""Environment variable naming the cache folder (default: $XDG_CACHE_HOME/iiwa-reach or ~/.cache/iiwa-reach)."""


def cache_dir() -> Path:
    """The folder resolved URDFs are written to."""
    explicit = os.environ.get(CACHE_ENV)
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "iiwa-reach"


def resolve_uris(text: str, package_roots: tuple[str, ...]) -> str:
    """`text` with every `filename="package://<pkg>/<path>"` replaced by the absolute path of
    `<root>/<pkg>/<path>` for the first root that holds it. Raises ValueError naming the URI when none does."""

    def absolute(match: re.Match) -> str:
        relative = match.group(1)
        for root in package_roots:
            candidate = os.path.join(root, relative)
            if os.path.isfile(candidate):
                return f'filename="{os.path.abspath(candidate)}"'
        raise ValueError(f"package://{relative} is not under any of the package roots {list(package_roots)}")

    return PACKAGE_URI.sub(absolute, text)


@dataclass(frozen=True)
class UrdfEdits:
    """Changes applied to a URDF's text before it is cached.

    Attributes:
        fixed_joints: names of joints made `fixed` (a gripper's fingers), their limits dropped.
        massless_links: names of links without an `<inertial>` that get one of mass 0 (so PyBullet
            does not give them its default 1 kg); a name that has an inertial or is absent is an error.
    """

    fixed_joints: tuple[str, ...] = ()
    massless_links: tuple[str, ...] = ()

    def apply(self, text: str) -> str:
        """The edited URDF text; ValueError naming any joint or link that is not there as described."""
        if not self.fixed_joints and not self.massless_links:
            return text
        robot = ET.fromstring(text)
        joints = {joint.get("name"): joint for joint in robot.findall("joint")}
        links = {link.get("name"): link for link in robot.findall("link")}
        for name in self.fixed_joints:
            if name not in joints:
                raise ValueError(f"fixed_joints: joint {name!r} is not in the URDF")
            joints[name].set("type", "fixed")
            for tag in ("limit", "axis", "dynamics", "mimic", "safety_controller"):
                for child in joints[name].findall(tag):
                    joints[name].remove(child)
        for name in self.massless_links:
            if name not in links or links[name].find("inertial") is not None:
                raise ValueError(f"massless_links: {name!r} must name a link of the URDF without an <inertial>")
            inertial = ET.SubElement(links[name], "inertial")
            ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
            ET.SubElement(inertial, "mass", value="0")
            ET.SubElement(inertial, "inertia", ixx="0", ixy="0", ixz="0", iyy="0", iyz="0", izz="0")
        return ET.tostring(robot, encoding="unicode")


def resolved_urdf(urdf_path: str | os.PathLike, package_roots: tuple[str, ...], edits: UrdfEdits | None = None) -> str:
    """The path of a cached copy of `urdf_path` whose `package://` URIs are absolute paths under
    `package_roots` (see `resolve_uris`), with `edits` applied. The copy is named by a hash of its
    text, so it is written once per content and a changed source or package location gets a new file;
    writing is atomic, so processes that resolve the same URDF at once do not see a partial file. Where
    the cache cannot be written, the system's temporary folder is used."""
    text = resolve_uris(Path(urdf_path).read_text(), package_roots)
    if edits is not None:
        text = edits.apply(text)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    name = f"{Path(urdf_path).stem}-{digest}.urdf"
    for folder in (cache_dir() / "urdf", Path(tempfile.gettempdir()) / "iiwa-reach" / "urdf"):
        if (folder / name).is_file():
            return str(folder / name)
        try:  # a read-only home (some CI sandboxes): fall back to the temporary folder
            folder.mkdir(parents=True, exist_ok=True)
            return _write_atomically(folder / name, text)
        except OSError:
            continue
    raise OSError(f"cannot write the resolved copy of {urdf_path} to {cache_dir()} or the temporary folder")


def _write_atomically(target: Path, text: str) -> str:
    handle, temporary = tempfile.mkstemp(dir=target.parent, suffix=".tmp")
    with os.fdopen(handle, "w") as stream:
        stream.write(text)
    os.replace(temporary, target)
    return str(target)
