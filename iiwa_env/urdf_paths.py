"""URDFs whose meshes are `package://` URIs, made loadable by PyBullet.

PyBullet looks for a mesh only under the URDF's own folder, so `package://<pkg>/...` URIs (the ROS
convention, which Pinocchio resolves from package directories) do not load there. `resolved_urdf`
writes a copy of a URDF with every such URI replaced by the absolute path of the file it names,
found under the given package roots, into a per-user cache, and returns its path. Both PyBullet and
Pinocchio then load that one copy. Nothing of the packages is copied: only the URDF text.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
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


def resolved_urdf(urdf_path: str | os.PathLike, package_roots: tuple[str, ...]) -> str:
    """The path of a cached copy of `urdf_path` whose `package://` URIs are absolute paths under
    `package_roots` (see `resolve_uris`). The copy is named by a hash of its text, so it is written
    once per content and a changed source or package location gets a new file; writing is atomic,
    so processes that resolve the same URDF at once do not see a partial file. Where the cache cannot
    be written, the system's temporary folder is used."""
    text = resolve_uris(Path(urdf_path).read_text(), package_roots)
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
