"""Forward kinematics with yourdfpy on a third-party URDF (example-robot-data's Panda, with
meshes and a mimic joint).

Reads JSON on stdin: {"configurations": [{"<joint>": value, ...}, ...]}
Writes JSON on stdout: {"urdf": path, "package_path": dir, "links": [name, ...],
"poses": [[4x4 per link] per configuration]}
"""
import json
import os
import sys
import sysconfig

import yourdfpy

SHARE = os.path.join(sysconfig.get_paths()["purelib"], "cmeel.prefix", "share")
URDF = os.path.join(SHARE, "example-robot-data", "robots", "panda_description", "urdf", "panda.urdf")


def main():
    request = json.load(sys.stdin)
    robot = yourdfpy.URDF.load(URDF, load_meshes=False, build_scene_graph=True)
    links = [link.name for link in robot.robot.links]
    poses = []
    for cfg in request["configurations"]:
        robot.update_cfg(cfg)
        poses.append([robot.get_transform(name, robot.base_link).tolist() for name in links])
    json.dump({"urdf": URDF, "package_path": SHARE, "links": links, "poses": poses}, sys.stdout)


if __name__ == "__main__":
    main()
