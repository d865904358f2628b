"""Writes the demonstration trajectories the bundled skills learn their DMPs from
(assets/skills/demos/*.csv): smooth end-effector paths shaped as a person moves a gripper,
sampled at 100 Hz. Run from the repository root: python3 tools/make_skill_demos.py
"""
import math
import os

OUT = os.path.join("assets", "skills", "demos")


def minjerk(s):
    return s * s * s * (10 - 15 * s + 6 * s * s)


def quat_about(axis, angle):
    n = math.sqrt(sum(a * a for a in axis))
    h = 0.5 * angle
    return [math.cos(h)] + [math.sin(h) * a / n for a in axis]


def qmul(a, b):
    return [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]


def write(name, rows):
    with open(os.path.join(OUT, name), "w") as f:
        f.write("t,x,y,z,qw,qx,qy,qz\n")
        for row in rows:
            f.write(",".join(f"{v:.6f}" for v in row) + "\n")


DOWN = [0.0, 1.0, 0.0, 0.0]  # gripper pointing down


def main():
    os.makedirs(OUT, exist_ok=True)
    n = 101
    # Reach: 0.25 m down and 0.1 m across, the last part straight down onto the grasp.
    rows = []
    for i in range(n):
        s = i / (n - 1)
        x = 0.1 * (1 - minjerk(min(1.0, s / 0.7)))
        z = 0.25 * (1 - minjerk(s))
        rows.append([s * 1.0, x, 0.0, z] + DOWN)
    write("reach.csv", rows)
    # Transport: 0.4 m across with a 0.08 m rise in the middle.
    rows = []
    for i in range(n):
        s = i / (n - 1)
        m = minjerk(s)
        rows.append([s * 1.5, 0.4 * m, 0.0, 0.08 * math.sin(math.pi * m)] + DOWN)
    write("transport.csv", rows)
    # Tilt: roll 2.2 rad about the gripper's approach (z) axis, hold while it pours, and
    # roll back. The planner levels the approach of a side grasp before pouring, so the
    # roll turns the object's opening about 30 degrees below the horizontal.
    rows = []
    for i in range(n):
        s = i / (n - 1)
        if s < 0.3:
            a = 2.2 * minjerk(s / 0.3)
        elif s < 0.7:
            a = 2.2
        else:
            a = 2.2 * (1 - minjerk((s - 0.7) / 0.3))
        rows.append([s * 4.0, 0.0, 0.0, 0.0] + qmul(DOWN, quat_about([0, 0, 1], a)))
    write("tilt.csv", rows)


if __name__ == "__main__":
    main()
