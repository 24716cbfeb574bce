#!/usr/bin/env python3
"""Reference distances with coal (Pinocchio's collision library), for tests/meshes.rs.

Reads {"pairs": [{"a": [[x, y, z]...], "b": [[x, y, z]...] | null, "sphere": [x, y, z, r] | null}]}
on stdin: `a` is a point set in world coordinates whose convex hull coal builds (qhull), and
`b` another one or `sphere` a ball. Prints {"distances": [d...]}: coal's distance between the
hulls (or the hull and the ball), negative in penetration.

Exits 2 with a message naming `pip install pin` (which brings coal) when coal is missing.
"""
import json
import sys

try:
    import coal
    import numpy as np
except ImportError as e:
    sys.exit(f"coal is not installed ({e}); run `pip install pin`")


def hull(points):
    v = coal.StdVec_Vec3s()
    for p in points:
        v.append(np.array(p, dtype=float))
    return coal.Convex.convexHull(v, False, None)


def main():
    pairs = json.load(sys.stdin)["pairs"]
    identity = coal.Transform3s()
    out = []
    for p in pairs:
        a = hull(p["a"])
        if p.get("sphere") is not None:
            x, y, z, r = p["sphere"]
            b, tb = coal.Sphere(r), coal.Transform3s()
            tb.setTranslation(np.array([x, y, z]))
        else:
            b, tb = hull(p["b"]), identity
        out.append(coal.distance(a, identity, b, tb, coal.DistanceRequest(), coal.DistanceResult()))
    json.dump({"distances": out}, sys.stdout)


if __name__ == "__main__":
    main()
