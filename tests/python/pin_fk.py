#!/usr/bin/env python3
"""Reference forward kinematics with Pinocchio, for tests/real_urdfs.rs.

`pin_fk.py robots`  prints the robots folder of the example-robot-data package.
`pin_fk.py fk`      reads {"cases": [{"urdf": PATH, "joints": [NAME...], "configs": [[q...]...]}]}
                    on stdin, where `joints` names the configuration joints in the caller's order
                    (URDF joint names) and each config gives their positions [rad or m]. It
                    prints {"cases": [{"links": N, "joint_types": {TYPE: COUNT}, "error": null |
                    MESSAGE, "mimic_by_hand": BOOL, "poses": [{LINK: [x, y, z, r00, r10, r20,
                    r01, ...]}...]}]}: every link's world pose (rotation column-major) for each
                    config on a fixed base. Mimic joints are Pinocchio's dependent joints
                    (`mimic=True`) where it accepts them, else (`mimic_by_hand`) joints of their
                    own set to `multiplier * driver + offset` from the XML.

Exits 2 with a message naming `pip install pin example-robot-data` when a package is missing.
"""
import json
import math
import os
import sys
import sysconfig
import xml.etree.ElementTree as ET

INSTALL = "pip install pin example-robot-data"


def robots_dir():
    candidates = []
    try:
        import example_robot_data  # noqa: F401  (older releases have a Python module)

        candidates.append(os.path.join(os.path.dirname(example_robot_data.__file__), "robots"))
    except ImportError:
        pass
    for key in ("purelib", "platlib"):
        candidates.append(os.path.join(sysconfig.get_paths()[key], "cmeel.prefix", "share", "example-robot-data", "robots"))
    for c in candidates:
        if os.path.isdir(c):
            return c
    sys.exit(f"example-robot-data is not installed (looked in {candidates}); run `{INSTALL}`")


def description(path):
    """Links, joint types and mimic laws read straight from the XML (independent of both
    importers). A mimic of a joint that does not exist is left out: it is an independent joint."""
    root = ET.parse(path).getroot()
    types, mimics = {}, {}
    names = {j.get("name") for j in root.findall("joint")}
    for j in root.findall("joint"):
        m = j.find("mimic")
        t = "mimic" if m is not None and j.get("type") != "fixed" else j.get("type")
        types[t] = types.get(t, 0) + 1
        if t == "mimic" and m.get("joint") in names:
            mimics[j.get("name")] = (m.get("joint"), float(m.get("multiplier", 1)), float(m.get("offset", 0)))
    return len(root.findall("link")), types, mimics


def fk(case, pin):
    import numpy as np

    links, types, mimics = description(case["urdf"])
    out = {"links": links, "joint_types": types, "error": None, "poses": [], "mimic_by_hand": False}
    if links == 0:
        out["error"] = "no links"
        return out
    try:
        model = pin.buildModelFromUrdf(case["urdf"], mimic=True)
    except Exception:
        # Pinocchio's mimic support needs the driver built before the mimic (it refuses romeo
        # and talos); then the mimic joints are joints of their own, set by hand from the XML.
        try:
            model = pin.buildModelFromUrdf(case["urdf"])
            out["mimic_by_hand"] = True
        except Exception as e:  # Pinocchio raises plain RuntimeErrors
            out["error"] = f"pinocchio: {e}"
            return out
    data = model.createData()
    index = {name: i for i, name in enumerate(model.names)}
    body_frames = [f for f in model.frames if f.type == pin.FrameType.BODY]
    independent = {n for n, j in zip(model.names[1:], model.joints[1:]) if j.nq > 0}
    expected = set(case["joints"]) | (set(mimics) if out["mimic_by_hand"] else set())
    if independent != expected:
        out["error"] = f"configuration joints differ: pinocchio {sorted(independent)}, expected {sorted(expected)}"
        return out
    for config in case["configs"]:
        given = dict(zip(case["joints"], config))

        def value(name):
            if name in given:
                return given[name]
            driver, m, o = mimics[name]
            return m * value(driver) + o

        q = pin.neutral(model)
        for name in independent:
            j = model.joints[index[name]]
            v = value(name)
            if j.nq == 2:  # continuous: (cos θ, sin θ)
                q[j.idx_q], q[j.idx_q + 1] = math.cos(v), math.sin(v)
            elif j.nq == 1:
                q[j.idx_q] = v
            else:
                out["error"] = f"joint {name} has {j.nq} coordinates in pinocchio"
                return out
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        poses = {}
        for f in body_frames:
            m = data.oMf[model.getFrameId(f.name, pin.FrameType.BODY)]
            poses[f.name] = list(np.asarray(m.translation)) + list(np.asarray(m.rotation).flatten(order="F"))
        out["poses"].append(poses)
    return out


def main():
    if len(sys.argv) != 2 or sys.argv[1] not in ("robots", "fk"):
        sys.exit(__doc__)
    if sys.argv[1] == "robots":
        print(robots_dir())
        return
    try:
        import pinocchio as pin
    except ImportError:
        print(f"pinocchio is not installed; run `{INSTALL}`", file=sys.stderr)
        sys.exit(2)
    request = json.load(sys.stdin)
    json.dump({"cases": [fk(c, pin) for c in request["cases"]]}, sys.stdout)


if __name__ == "__main__":
    main()
