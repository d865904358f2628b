"""Fits and runs DMPs with movement_primitives (the reference formulation).

Reads JSON on stdin: {"cases": [{"times": [..], "rows": [[..]], "weights": n, "start": [..],
"goal": [..], "time": T, "dt": dt, "cartesian": bool}]}
Writes JSON on stdout: {"results": [{"times": [..], "rows": [[..]]}]}
"""
import json
import sys

import numpy as np
from movement_primitives.dmp import DMP, CartesianDMP


def main():
    request = json.load(sys.stdin)
    results = []
    for case in request["cases"]:
        T = np.array(case["times"], dtype=float)
        Y = np.array(case["rows"], dtype=float)
        if case.get("cartesian"):
            dmp = CartesianDMP(execution_time=T[-1] - T[0], dt=case["dt"], n_weights_per_dim=case["weights"])
        else:
            dmp = DMP(Y.shape[1], execution_time=T[-1] - T[0], dt=case["dt"], n_weights_per_dim=case["weights"])
        dmp.imitate(T, Y)
        dmp.configure(start_y=np.array(case["start"]), goal_y=np.array(case["goal"]))
        dmp.execution_time_ = case["time"]
        t, y = dmp.open_loop()
        results.append({"times": t.tolist(), "rows": y.tolist()})
    json.dump({"results": results}, sys.stdout)


if __name__ == "__main__":
    main()
