"""Write franka-sim's FR3 physics model (MJCF) from the project's FR3 URDF, with joint armature and damping.

Run by `baselines.robot.franka_sim` with franka-sim's own interpreter (its virtual environment holds the mujoco
it pins), never imported by this project: `python franka_sim_plant.py URDF MJCF ARMATURE_KGM2 DAMPING_NMS`.

MuJoCo reads the URDF's inertials, limits and <dynamics friction> (its frictionloss); a URDF has no armature, and
without one the wrist's links (0.0002-0.002 kg m^2 about their axes) make franka-sim's own joint-position servo
(2000 N m/rad on joints 5-7, used for homing and for holding the arm when a motion ends) unstable at its 1 ms
step. `fusestatic="false"` keeps the flange body (link8).
"""

from __future__ import annotations

import sys


def write_plant(urdf_path: str, mjcf_path: str, *, armature_kgm2: float, damping_nms: float) -> None:
    """The MJCF of `urdf_path` with every revolute joint's armature and damping set, written to `mjcf_path`."""
    import mujoco  # franka-sim's environment has it; the project's may not

    with open(urdf_path, encoding="utf-8") as stream:
        text = stream.read()
    compiler = '<mujoco><compiler fusestatic="false" discardvisual="true"/></mujoco>'
    start = text.index("<robot")
    head_end = text.index(">", start) + 1
    spec = mujoco.MjSpec.from_string(text[:head_end] + compiler + text[head_end:])
    for joint in spec.joints:
        if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
            joint.armature, joint.damping = armature_kgm2, damping_nms
    spec.compile()
    with open(mjcf_path, "w", encoding="utf-8") as stream:
        stream.write(spec.to_xml())


def main(argv: list[str]) -> int:
    if len(argv) != 4:
        print("usage: franka_sim_plant.py URDF MJCF ARMATURE_KGM2 DAMPING_NMS", file=sys.stderr)
        return 2
    write_plant(argv[0], argv[1], armature_kgm2=float(argv[2]), damping_nms=float(argv[3]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
