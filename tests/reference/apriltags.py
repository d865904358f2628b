"""AprilTag detections and poses by pupil-apriltags for sous's tests.

stdin: {"items": [{"image": PATH, "family": NAME, "camera": [fx, fy, cx, cy], "tag_size": M}]}
stdout: [[{"id", "hamming", "decision_margin", "center", "corners", "t", "R"}, ...], ...]
one list per item; R is AprilTag's rotation (tag frame: x right, y down, z into the tag),
row by row.

AprilTag's C pose code can corrupt its heap and kill the process (AprilRobotics/apriltag
issues 22 and 130, after "Error, more than one new minima found."). The detection therefore
runs in a child process; when the child dies, each item is run on its own, again once, then
without the pose: its detections then have "t" and "R" null. An item whose detection itself
kills the child is null. What happened is written on stderr. (Seen here: signal 11 now and
then on the 17 pictures of tests/tags.rs in one process, and not on any of them alone.)
"""
import json
import subprocess
import sys


def detect(items, pose):
    import numpy as np
    from PIL import Image
    import pupil_apriltags

    detectors = {}
    out = []
    for item in items:
        family = item["family"]
        if family not in detectors:
            detectors[family] = pupil_apriltags.Detector(families=family)
        image = np.asarray(Image.open(item["image"]).convert("L"), dtype=np.uint8)
        found = detectors[family].detect(
            image,
            estimate_tag_pose=pose,
            camera_params=tuple(item["camera"]),
            tag_size=item["tag_size"],
        )
        out.append(
            [
                {
                    "id": int(d.tag_id),
                    "hamming": int(d.hamming),
                    "decision_margin": float(d.decision_margin),
                    "center": [float(x) for x in d.center],
                    "corners": [[float(x) for x in c] for c in d.corners],
                    "t": [float(x) for x in np.asarray(d.pose_t).ravel()] if pose else None,
                    "R": [float(x) for x in np.asarray(d.pose_R).ravel()] if pose else None,
                }
                for d in found
            ]
        )
    return out


def in_child(items, pose):
    """The detections of `items` from a child process, or None if it failed."""
    mode = "--pose" if pose else "--no-pose"
    done = subprocess.run(
        [sys.executable, __file__, mode],
        input=json.dumps(items).encode(),
        capture_output=True,
    )
    sys.stderr.write(done.stderr.decode(errors="replace"))
    if done.returncode != 0:
        how = f"signal {-done.returncode}" if done.returncode < 0 else f"exit {done.returncode}"
        names = ", ".join(f"{i['image']} ({i['family']})" for i in items)
        print(f"apriltags.py: pupil-apriltags ended by {how} on {names}", file=sys.stderr)
        return None
    return json.loads(done.stdout)


def main():
    if len(sys.argv) == 2 and sys.argv[1] in ("--pose", "--no-pose"):
        json.dump(detect(json.load(sys.stdin), sys.argv[1] == "--pose"), sys.stdout)
        return
    items = json.load(sys.stdin)["items"]
    out = in_child(items, True)
    if out is None:
        out = []
        for item in items:
            found = in_child([item], True) or in_child([item], True) or in_child([item], False)
            out.append(found[0] if found else None)
    json.dump(out, sys.stdout)


main()
