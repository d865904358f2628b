"""AprilTag detections and poses by pupil-apriltags for sous's tests.

stdin: {"items": [{"image": PATH, "family": NAME, "camera": [fx, fy, cx, cy], "tag_size": M}]}
stdout: [[{"id", "hamming", "decision_margin", "center", "corners", "t", "R"}, ...], ...]
one list per item; R is AprilTag's rotation (tag frame: x right, y down, z into the tag),
row by row.
"""
import json
import sys

import numpy as np
from PIL import Image
import pupil_apriltags

request = json.load(sys.stdin)
detectors = {}
out = []
for item in request["items"]:
    family = item["family"]
    if family not in detectors:
        detectors[family] = pupil_apriltags.Detector(families=family)
    image = np.asarray(Image.open(item["image"]).convert("L"), dtype=np.uint8)
    found = detectors[family].detect(
        image,
        estimate_tag_pose=True,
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
                "t": [float(x) for x in np.asarray(d.pose_t).ravel()],
                "R": [float(x) for x in np.asarray(d.pose_R).ravel()],
            }
            for d in found
        ]
    )
json.dump(out, sys.stdout)
