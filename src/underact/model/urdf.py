"""URDF hands: compiled through MuJoCo's own URDF importer, with the two things it leaves out.

MuJoCo reads URDF, but for a hand two of its URDF defaults get in the way, and one thing URDF
cannot say at all:

* **The root link is the palm.** MuJoCo fuses a URDF's links without joints into their parent
  (``fusestatic``), so the root link would vanish into the world body and the hand would have no
  base to place. underact compiles URDFs with ``fusestatic`` off: the root link stays a body, and
  it is the hand's base (:class:`~underact.model.hand.Hand`).
* **Mesh file names.** ``package://PKG/path`` names are resolved to a folder named ``PKG`` in the
  URDF's folder or one above it, or under an entry of ``ROS_PACKAGE_PATH``; relative names are
  relative to the URDF's folder (where MuJoCo would look only for the bare file name). A mesh
  that cannot be found is an error naming the URDF and the mesh.
* **Tendons, actuators and joint springs** are not part of URDF (MuJoCo ignores
  ``<transmission>``; URDF joints have no stiffness). A URDF hand therefore loads with no
  actuators and no springs. ``underact hand HAND.urdf --mjcf hand.xml`` writes the MJCF MuJoCo
  compiles it to (absolute mesh paths), to which the tendons (``<tendon><fixed>``), actuators
  (``<actuator><motor tendon=…>``) and joint ``stiffness``/``springref`` are added by hand.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import mujoco

from underact.exceptions import ModelError

__all__ = ["is_urdf", "urdf_spec"]


def is_urdf(path: Path) -> bool:
    """Whether ``path`` is a URDF file: a ``.urdf`` name, or a ``<robot>`` root element."""
    if path.suffix.lower() == ".urdf":
        return True
    try:
        for _, element in ElementTree.iterparse(path, events=("start",)):
            return bool(element.tag == "robot")
    except (ElementTree.ParseError, OSError):
        return False  # MuJoCo's own parser reports what is wrong with it
    return False


def urdf_spec(path: Path) -> mujoco.MjSpec:
    """The editable MuJoCo spec of a URDF hand (module docstring), ready to compile.

    Raises
    ------
    ModelError
        MuJoCo cannot read the file, or a mesh it names is not found.
    """
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except ValueError as err:
        raise ModelError(f"{path}: MuJoCo could not read the URDF: {err}") from err
    spec.compiler.fusestatic = False
    for mesh in spec.meshes:
        mesh.file = str(_mesh_file(path, mesh.file))
    return spec


def _mesh_file(urdf: Path, name: str) -> Path:
    """The mesh file a URDF's ``filename`` means (module docstring), absolute."""
    folder = urdf.resolve().parent
    if name.startswith("package://"):
        package, _, rest = name.removeprefix("package://").partition("/")
        roots = [folder, *folder.parents]
        roots += [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
        for root in roots:
            for candidate in ((root / rest,) if root.name == package else ()) + (
                    root / package / rest,):
                if candidate.is_file():
                    return candidate
        raise ModelError(f"{urdf}: mesh {name!r}: no folder of package {package!r} holds "
                         f"{rest!r} (looked in {folder} and the folders above it, and in "
                         "ROS_PACKAGE_PATH); set ROS_PACKAGE_PATH to the folder that holds "
                         f"{package!r}, or name the mesh relative to the URDF")
    plain = Path(name.removeprefix("file://"))
    for candidate in (plain if plain.is_absolute() else folder / plain, folder / plain.name):
        if candidate.is_file():
            return candidate
    raise ModelError(f"{urdf}: mesh {name!r} not found (looked for {folder / plain})")
