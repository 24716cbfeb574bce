"""MuJoCo drives the Panda, secmpc controls it: examples/pick_place.seq in a simulator no one
here wrote.

The MuJoCo model is built from the program itself: the robot from the stdlib URDF (the same
file the program was compiled from), and the table and the boxes from the program's scene
(their shapes and initial poses), the boxes on free joints. Every 30 ms the controller gets
the joint state and the boxes' poses as MuJoCo has them; between cycles a computed-torque PD
law (gravity, Coriolis and the mass matrix from MuJoCo) tracks the commanded short path at
MuJoCo's 2 ms step. The gripper's fingers are fixed in the URDF, so a `close` event welds the
nearest box to the tool centre point (a MuJoCo weld equality switched on, at the relative
pose it has then) and `open` releases it. The robot's links do not collide in MuJoCo (the
controller keeps them clear of the scene); the boxes collide with the table and each other.

Runs headless and prints the phases, the events and `done`; exits 1 when the task is not
done within the time limit or the red box does not end up resting on the green one.

    pip install ./python mujoco
    python python/examples/mujoco_pick_place.py [--limit 30] [--cycle 0.03]
"""

import argparse
import json
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

import secmpc

ROOT = Path(__file__).resolve().parents[2]
TASK = ROOT / "examples" / "pick_place.seq"
URDF = ROOT / "stdlib" / "robots" / "panda.urdf"

TIMESTEP = 0.002  # MuJoCo step [s]
OMEGA = 40.0  # natural frequency of the tracking law [rad/s], critically damped
BOX_MASS = 0.2  # [kg]
GRASP_RADIUS = 0.05  # a `close` grasps the nearest box within this distance of the tcp [m]


def build_model(program: secmpc.Program, robot: str):
    """The MuJoCo model of the program's scene; returns it with the names of the boxes' bodies
    in program order."""
    urdf = URDF.read_text()
    # Keep the fixed links (the tcp is one) as bodies, and give links without inertial data
    # the mass of their collision shapes.
    urdf = urdf.replace(
        '<robot name="panda">',
        '<robot name="panda"><mujoco><compiler fusestatic="false" discardvisual="false" '
        'inertiafromgeom="true" balanceinertia="true"/></mujoco>',
        1,
    )
    spec = mujoco.MjSpec.from_string(urdf)
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = 0, 0
    scene = json.loads(program.to_json())["scene"]["frames"]
    objects = set(program.objects)
    for frame in scene:
        world = frame["parent"] == 0
        static = world and frame["object"] is None and not frame["name"].startswith(robot + ".")
        if not (static or frame["name"] in objects):
            continue
        origin = frame["origin"]
        body = spec.worldbody
        if frame["name"] in objects:
            body = spec.worldbody.add_body(name=frame["name"], pos=origin["translation"], quat=origin["rotation"])
            body.add_freejoint()
        for shape in frame["shapes"]:
            g = shape["geometry"]
            if g["type"] != "box":
                raise SystemExit(f"this host models box shapes only, not {g['type']} ({frame['name']})")
            pos, quat = shape["origin"]["translation"], shape["origin"]["rotation"]
            if body is spec.worldbody:
                pos = list(np.add(origin["translation"], pos))
                quat = origin["rotation"]
            geom = body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=g["half_extents"], pos=pos, quat=quat)
            if body is not spec.worldbody:
                geom.mass = BOX_MASS
                geom.friction = [1.0, 0.005, 0.0001]
    for name in program.objects:
        spec.add_equality(
            type=mujoco.mjtEq.mjEQ_WELD,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            name1="tcp",
            name2=name,
            active=False,
            name=f"grasp_{name}",
        )
    return spec.compile()


class Host:
    """The MuJoCo world and what secmpc needs of it."""

    def __init__(self, program: secmpc.Program):
        robot = program.joints[0].split(".")[0]
        self.model = build_model(program, robot)
        self.data = mujoco.MjData(self.model)
        m = self.model
        joint = lambda name: m.joint(name.split(".", 1)[1])  # "panda.joint1" -> "joint1"
        self.qadr = np.array([joint(j).qposadr[0] for j in program.joints])
        self.dadr = np.array([joint(j).dofadr[0] for j in program.joints])
        self.boxes = [m.body(name).id for name in program.objects]
        self.welds = [m.equality(f"grasp_{name}").id for name in program.objects]
        self.tcp = m.body("tcp").id
        self.names = program.objects
        self.data.qpos[self.qadr] = program.home
        mujoco.mj_forward(m, self.data)
        self.q, self.qdot = np.zeros(len(self.qadr)), np.zeros(len(self.qadr))
        self.q_ref, self.qdot_ref = np.zeros(len(self.qadr)), np.zeros(len(self.qadr))
        self.acc, self.force = np.zeros(m.nv), np.zeros(m.nv)
        self.held = None
        self.worst_error = 0.0  # largest joint tracking error seen [rad]

    def sense(self):
        """Joint positions and velocities, and every box's pose (position, quaternion w x y z)."""
        self.q[:] = self.data.qpos[self.qadr]
        self.qdot[:] = self.data.qvel[self.dadr]
        objects = {n: (self.data.xpos[b].copy(), self.data.xquat[b].copy()) for n, b in zip(self.names, self.boxes)}
        return self.q, self.qdot, objects

    def event(self, name: str, frames):
        """`close`: weld the nearest box to the tcp where it is; `open`: release it."""
        d, m = self.data, self.model
        if name == "close":
            dist = [np.linalg.norm(d.xpos[b] - d.xpos[self.tcp]) for b in self.boxes]
            k = int(np.argmin(dist))
            if dist[k] > GRASP_RADIUS:
                print(f"    close: no box within {GRASP_RADIUS} m of the tcp (nearest {dist[k]:.3f} m)")
                return
            # The weld holds body2 at relpos/relquat in body1's (the tcp's) frame.
            b, e = self.boxes[k], self.welds[k]
            rot = d.xmat[self.tcp].reshape(3, 3)
            m.eq_data[e, 0:3] = 0.0
            m.eq_data[e, 3:6] = rot.T @ (d.xpos[b] - d.xpos[self.tcp])
            inverse = np.zeros(4)
            mujoco.mju_negQuat(inverse, d.xquat[self.tcp])
            mujoco.mju_mulQuat(m.eq_data[e, 6:10], inverse, d.xquat[b])
            m.eq_data[e, 10] = 1.0
            d.eq_active[e] = 1
            self.held = k
            print(f"    close: grasped `{self.names[k]}` ({dist[k] * 1000:.1f} mm from the tcp)")
        elif name == "open" and self.held is not None:
            d.eq_active[self.welds[self.held]] = 0
            print(f"    open: released `{self.names[self.held]}`")
            self.held = None

    def move(self, name: str, by):
        """Moves a box by `by` [m] (a perturbation the controller sees only through sensing)."""
        adr = self.model.jnt_qposadr[self.model.body_jntadr[self.boxes[self.names.index(name)]]]
        self.data.qpos[adr : adr + 3] += by
        mujoco.mj_forward(self.model, self.data)
        print(f"{self.data.time:7.2f} s  moved `{name}` by {by} m")

    def follow(self, cmd: secmpc.Command, duration: float):
        """Tracks the command's short path for `duration` [s] with computed-torque PD."""
        m, d = self.model, self.data
        kp, kd = OMEGA**2, 2.0 * OMEGA
        for _ in range(int(round(duration / TIMESTEP))):
            cmd.sample(d.time + TIMESTEP, self.q_ref, self.qdot_ref)
            self.acc[:] = 0.0
            self.acc[self.dadr] = kp * (self.q_ref - d.qpos[self.qadr]) + kd * (self.qdot_ref - d.qvel[self.dadr])
            mujoco.mj_mulM(m, d, self.force, self.acc)
            d.qfrc_applied[self.dadr] = d.qfrc_bias[self.dadr] + self.force[self.dadr]
            mujoco.mj_step(m, d)
            self.worst_error = max(self.worst_error, float(np.max(np.abs(self.q_ref - d.qpos[self.qadr]))))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--limit", type=float, default=30.0, help="simulated time limit [s]")
    parser.add_argument("--cycle", type=float, default=0.03, help="control cycle [s]")
    parser.add_argument(
        "--move-green",
        action="store_true",
        help="0.2 s into place.preplace, move the green box 7 cm (the program's target_moved scenario, done to MuJoCo's state)",
    )
    args = parser.parse_args()

    program = secmpc.compile(TASK)
    ctrl = secmpc.Controller(program)
    host = Host(program)
    print(f"{TASK.name}: {len(program.joints)} joints, objects {', '.join(program.objects)}; "
          f"MuJoCo {mujoco.__version__}, step {TIMESTEP * 1000:.0f} ms, cycle {args.cycle * 1000:.0f} ms")
    phase, cycle_us, wall = None, [], time.perf_counter()
    done, move_at = False, None
    while host.data.time <= args.limit:
        if move_at is not None and host.data.time >= move_at:
            host.move("green", [-0.05, 0.07, 0.0])
            move_at = None
        q, qdot, objects = host.sense()
        start = time.perf_counter()
        cmd = ctrl.cycle(host.data.time, q, qdot, objects)
        cycle_us.append((time.perf_counter() - start) * 1e6)
        for name, frames in cmd.events:
            print(f"{host.data.time:7.2f} s  event {name}({', '.join(frames)})")
            host.event(name, frames)
        for w in cmd.warnings:
            print(f"{host.data.time:7.2f} s  warning: {w}")
        if cmd.phase != phase:
            phase = cmd.phase
            print(f"{host.data.time:7.2f} s  phase {phase} (expected to go {cmd.time_to_go:.2f} s)")
            if args.move_green and phase == "place.preplace":
                move_at = host.data.time + 0.2
        if cmd.done:
            done = True
            break
        host.follow(cmd, args.cycle)
    t_done = host.data.time
    # Let the placed box settle, holding the final command.
    if done:
        host.follow(cmd, 1.0)
    red, green = (host.data.xpos[b] for b in host.boxes)
    sizes = [host.model.geom_size[host.model.body_geomadr[b]][2] for b in host.boxes]
    offset = red - green
    stacked = np.hypot(offset[0], offset[1]) < 0.03 and abs(offset[2] - sum(sizes)) < 0.01
    cycle_us.sort()
    print(
        f"{'done' if done else 'NOT done'} after {t_done:.2f} s simulated ({time.perf_counter() - wall:.1f} s wall); "
        f"cycle median {cycle_us[len(cycle_us) // 2]:.0f} µs, p99 {cycle_us[int(0.99 * (len(cycle_us) - 1))]:.0f} µs "
        f"over {len(cycle_us)} cycles"
    )
    print(f"largest joint tracking error {host.worst_error * 1000:.1f} mrad")
    print(f"red box relative to the green one: {np.round(offset, 4)} m ({'resting on it' if stacked else 'NOT on it'})")
    return 0 if done and stacked else 1


if __name__ == "__main__":
    sys.exit(main())
