"""Times movement_primitives on the benchmark's DMP work, for benches/motion.rs.

Usage: dmp_bench.py WHAT ITERATIONS, WHAT in {fit_rollout_7d, cartesian_rollout}.
Prints the seconds the ITERATIONS took (interpreter start-up and imports excluded).
"""
import sys
import time

import numpy as np
from movement_primitives.dmp import DMP, CartesianDMP
import pytransform3d.rotations as pr


def demo_7d():
    T = np.linspace(0.0, 1.0, 101)
    Y = np.column_stack([np.sin((d + 1) * T) + 0.1 * d for d in range(7)])
    return T, Y


def demo_pose():
    T = np.linspace(0.0, 1.0, 101)
    Y = np.empty((len(T), 7))
    for i, t in enumerate(T):
        Y[i, :3] = [0.4 + 0.2 * t, 0.1 * np.sin(4 * t), 0.3 + 0.15 * t * t]
        Y[i, 3:] = pr.quaternion_from_compact_axis_angle([0.2 * t, -0.4 * t, 1.2 * t])
    return T, Y


def main():
    what, iterations = sys.argv[1], int(sys.argv[2])
    if what == "fit_rollout_7d":
        T, Y = demo_7d()
        start = time.perf_counter()
        for _ in range(iterations):
            dmp = DMP(7, execution_time=1.0, dt=0.001, n_weights_per_dim=20)
            dmp.imitate(T, Y)
            dmp.open_loop()
    elif what == "cartesian_rollout":
        T, Y = demo_pose()
        dmp = CartesianDMP(execution_time=1.0, dt=0.001, n_weights_per_dim=20)
        dmp.imitate(T, Y)
        start = time.perf_counter()
        for _ in range(iterations):
            dmp.open_loop()
    else:
        raise SystemExit(f"unknown benchmark {what}")
    print(time.perf_counter() - start)


if __name__ == "__main__":
    main()
