"""Loads every URDF of pybullet_data (PyPI pybullet) and example-robot-data (PyPI) with
yourdfpy, and gives each one it loads seeded random configurations of its actuated joints and
the pose of every link in each (relative to the root link).

Reads JSON on stdin: {"configurations": K, "seed": S}
Writes JSON on stdout: {"roots": {"pybullet_data": dir, "example-robot-data": dir},
"package_paths": [dir, ...], "files": [{"path", "collection", "loaded", "error", "joints",
"configurations", "links", "poses"}]}
"""
import json
import os
import sys
import sysconfig
import warnings

import numpy as np
import pybullet_data
import yourdfpy

SHARE = os.path.join(sysconfig.get_paths()["purelib"], "cmeel.prefix", "share")
ROOTS = {
    "pybullet_data": pybullet_data.getDataPath(),
    "example-robot-data": os.path.join(SHARE, "example-robot-data", "robots"),
}


def urdfs(root):
    for folder, _, names in sorted(os.walk(root)):
        for name in sorted(names):
            if name.endswith(".urdf"):
                yield os.path.join(folder, name)


def limits(joint):
    if joint.type == "prismatic":
        lo, hi = -0.5, 0.5
    else:
        lo, hi = -np.pi, np.pi
    if joint.type in ("revolute", "prismatic") and joint.limit is not None:
        a = joint.limit.lower if joint.limit.lower is not None else lo
        b = joint.limit.upper if joint.limit.upper is not None else hi
        if np.isfinite(a) and np.isfinite(b) and a <= b:
            lo, hi = a, b
    return lo, hi


def one(path, collection, k, rng):
    entry = {"path": path, "collection": collection}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            robot = yourdfpy.URDF.load(
                path,
                load_meshes=False,
                build_scene_graph=True,
                build_collision_scene_graph=False,
                load_collision_meshes=False,
            )
    except Exception as e:  # yourdfpy refuses the file
        entry.update(loaded=False, error=f"{type(e).__name__}: {e}")
        return entry
    joints = [
        j for j in robot.actuated_joints if j.type in ("revolute", "continuous", "prismatic")
    ]
    links = [link.name for link in robot.robot.links]
    configurations, poses = [], []
    try:
        for _ in range(k):
            cfg = {j.name: float(rng.uniform(*limits(j))) for j in joints}
            robot.update_cfg(cfg)
            configurations.append(cfg)
            poses.append(
                [robot.get_transform(name, robot.base_link).reshape(-1).tolist() for name in links]
            )
    except Exception as e:
        entry.update(loaded=False, error=f"forward kinematics: {type(e).__name__}: {e}")
        return entry
    entry.update(
        loaded=True,
        error=None,
        joints=[j.name for j in joints],
        joint_types={j.name: j.type for j in robot.robot.joints},
        configurations=configurations,
        links=links,
        poses=poses,
    )
    return entry


def main():
    request = json.load(sys.stdin)
    rng = np.random.RandomState(request.get("seed", 0))
    k = request.get("configurations", 3)
    files = []
    for collection, root in ROOTS.items():
        for path in urdfs(root):
            files.append(one(path, collection, k, rng))
    json.dump(
        {
            "roots": ROOTS,
            "package_paths": [SHARE, ROOTS["pybullet_data"]],
            "files": files,
        },
        sys.stdout,
    )


if __name__ == "__main__":
    main()
