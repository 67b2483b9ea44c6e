"""Build the MuJoCo model of a terrain and the robot (MjSpec, no XML files).

Geom groups (the LiDAR casts at group 3, then at group 4 within its vegetation range):

====  =============================================  =========  ==========
group  geoms                                          collides   LiDAR sees
====  =============================================  =========  ==========
0      one heightfield per ground type (collision)    yes        no
1      the robot's chassis and wheels                 yes        no
3      triangle mesh of the visible surface           no         yes
4      triangle mesh of the vegetation tufts          no         yes
====  =============================================  =========  ==========

Wheel-ground contacts are frictionless in MuJoCo (condim 1): the tyre forces come from the
simulator's tyre model (world.py), which reads each contact's normal force. The chassis keeps
MuJoCo's Coulomb friction (condim 3) against the ground. The ground's solref/solimp dominate the
mix (the robot's geoms have a tiny solmix).

Ground types share one surface: heightfield k holds the true heights where the ground is of type
k (grown by one node, so neighbouring fields overlap exactly at their borders) and lies far below
elsewhere, so the union of all fields is the collision surface and each contact takes the
friction and softness of its field.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy import ndimage

from arte.core.types import Pose
from arte.sim.config import SimRobot
from arte.sim.terrain import Terrain

GROUP_COLLISION = 0
GROUP_ROBOT = 1
GROUP_RAY_GROUND = 3
GROUP_RAY_VEGETATION = 4
GROUND_RAY_GROUPS = np.array([0, 0, 0, 1, 0, 0], np.uint8)
VEGETATION_RAY_GROUPS = np.array([0, 0, 0, 0, 1, 0], np.uint8)
_DEEP_M = 0.5


@dataclass(frozen=True, slots=True)
class BuiltModel:
    """A compiled model and the ids the simulator needs."""

    model: mujoco.MjModel
    base_body: int
    base_qpos: int
    base_qvel: int
    wheel_actuators: tuple[int, int, int, int]  # front-left, front-right, rear-left, rear-right
    accel_adr: int
    gyro_adr: int
    imu_site: int
    lidar_site: int
    ray_ground_geoms: tuple[int, ...]
    ray_vegetation_geoms: tuple[int, ...]
    robot_geoms: tuple[int, ...]
    wheel_bodies: tuple[int, int, int, int]
    wheel_geoms: tuple[int, int, int, int]
    ground_friction: tuple[float, ...]  # per geom id: the ground type's friction, 0 elsewhere


def _grid_mesh(xs: np.ndarray, ys: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    gx, gy = np.meshgrid(xs, ys)
    verts = np.stack([gx, gy, z], axis=-1).reshape(-1, 3)
    idx = np.arange(z.size).reshape(z.shape)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return verts, faces


def _tuft_mesh(tufts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Octahedra (6 vertices, 8 faces) centred at tufts[:, :3] with half-size tufts[:, 3]."""
    unit = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    faces1 = np.array(
        [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]]
    )
    verts = tufts[:, None, :3] + tufts[:, None, 3:4] * unit[None]
    faces = faces1[None] + 6 * np.arange(len(tufts))[:, None, None]
    return verts.reshape(-1, 3), faces.reshape(-1, 3)


def _add_ray_mesh(
    spec: mujoco.MjSpec,
    name: str,
    verts: np.ndarray,
    faces: np.ndarray,
    group: int,
    rgba: list[float],
) -> None:
    spec.add_mesh(
        name=name,
        uservert=verts.ravel().tolist(),
        userface=faces.ravel().tolist(),
        inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL,
    )
    spec.worldbody.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=name,
        contype=0,
        conaffinity=0,
        group=group,
        rgba=rgba,
    )


def build_model(
    terrain: Terrain,
    robot: SimRobot,
    timestep_s: float,
    start: Pose,
    ground_tile_m: float = 1000.0,
    veg_tile_m: float = 5.0,
) -> BuiltModel:
    """Compile the model of `terrain` with the robot at `start` (its base pose).

    The LiDAR's meshes are cut into tiles of `ground_tile_m` (surface) and `veg_tile_m`
    (vegetation tufts).
    """
    spec = mujoco.MjSpec()
    spec.modelname = "arte_sim"
    spec.option.timestep = timestep_s
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    p = terrain.params
    w, h = p.size_m
    height = terrain.height.astype(np.float64)
    zlow = float(height.min()) - _DEEP_M

    # Collision heightfields, one per ground type present. MuJoCo rescales each field's data to
    # [0, 1]; the corner node is always deep so that the field's lowest value is `zlow`.
    for k, gt in enumerate(p.grounds):
        mine = terrain.ground == k
        if not mine.any():
            continue
        mine = ndimage.binary_dilation(mine, structure=np.ones((3, 3), bool))
        values = np.where(mine, height, zlow)
        values[0, 0] = zlow
        elev = max(float(values.max()) - zlow, 1e-3)
        spec.add_hfield(
            name=f"hfield_{gt.name}",
            size=[w / 2, h / 2, elev, _DEEP_M],
            nrow=height.shape[0],
            ncol=height.shape[1],
            userdata=((values - zlow) / elev).ravel().tolist(),
        )
        spec.worldbody.add_geom(
            name=f"ground_{gt.name}",
            type=mujoco.mjtGeom.mjGEOM_HFIELD,
            hfieldname=f"hfield_{gt.name}",
            pos=[0.0, 0.0, zlow],
            contype=0,
            conaffinity=1,
            group=GROUP_COLLISION,
            condim=1,
            friction=[gt.friction, 0.005, 0.0001],
            solref=[gt.timeconst_s, gt.dampratio],
            solimp=[0.9, 0.95, gt.solimp_width_m, 0.5, 2.0],
            rgba=[0.45, 0.4, 0.3, 1.0],
        )

    # Ray-only meshes, cut into tiles. MuJoCo's ray-mesh test walks every BVH node along the
    # whole ray (no early exit), so near-horizontal rays through a world-sized vegetation mesh
    # are slow; vegetation tiles beyond the vegetation pass's range are skipped per geom. The
    # surface stays one mesh (tiling it measured slower).
    step = round(p.ray_resolution_m / p.resolution_m)
    xs = -w / 2 + np.arange(height.shape[1]) * p.resolution_m
    ys = -h / 2 + np.arange(height.shape[0]) * p.resolution_m
    rx, ry, rz = xs[::step], ys[::step], terrain.smooth_height[::step, ::step]
    per = max(2, round(ground_tile_m / p.ray_resolution_m))
    ground_geoms: list[str] = []
    for r0 in range(0, len(ry) - 1, per):
        for c0 in range(0, len(rx) - 1, per):
            r1, c1 = min(r0 + per, len(ry) - 1), min(c0 + per, len(rx) - 1)
            verts, faces = _grid_mesh(
                rx[c0 : c1 + 1], ry[r0 : r1 + 1], rz[r0 : r1 + 1, c0 : c1 + 1]
            )
            name = f"ray_ground_{r0}_{c0}"
            _add_ray_mesh(spec, name, verts, faces, GROUP_RAY_GROUND, [0.5, 0.5, 0.5, 0.3])
            ground_geoms.append(name)
    veg_geoms: list[str] = []
    tufts = terrain.tufts
    if len(tufts):
        tx = np.floor((tufts[:, 0] + w / 2) / veg_tile_m).astype(np.int64)
        ty = np.floor((tufts[:, 1] + h / 2) / veg_tile_m).astype(np.int64)
        key = ty * 10_000 + tx
        for k in np.unique(key):
            verts, faces = _tuft_mesh(tufts[key == k])
            name = f"ray_vegetation_{k}"
            _add_ray_mesh(spec, name, verts, faces, GROUP_RAY_VEGETATION, [0.2, 0.6, 0.2, 0.6])
            veg_geoms.append(name)

    # The robot.
    r = robot
    base = spec.worldbody.add_body(
        name="base", pos=list(start.position), quat=list(start.orientation)
    )
    base.add_freejoint(name="base_free")
    base.add_geom(
        name="chassis",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[r.length_m / 2, r.width_m / 2, r.chassis_height_m / 2],
        pos=[0.0, 0.0, r.ground_clearance_m - r.wheel_radius_m + r.chassis_height_m / 2],
        mass=r.chassis_mass_kg,
        friction=[0.6, 0.005, 0.0001],
        condim=3,
        solmix=1e-6,
        contype=1,
        conaffinity=0,
        group=GROUP_ROBOT,
        rgba=[0.9, 0.75, 0.1, 1.0],
    )
    base.add_site(name="imu", pos=list(r.imu_mount_m))
    base.add_site(name="lidar", pos=list(r.lidar_mount_m))
    corners = [
        ("fl", r.wheelbase_m / 2, r.track_m / 2),
        ("fr", r.wheelbase_m / 2, -r.track_m / 2),
        ("rl", -r.wheelbase_m / 2, r.track_m / 2),
        ("rr", -r.wheelbase_m / 2, -r.track_m / 2),
    ]
    max_wheel_speed = 2.5 * r.max_speed_mps / r.wheel_radius_m
    for name, x, y in corners:
        wb = base.add_body(name=f"wheel_{name}", pos=[x, y, 0.0])
        wb.add_joint(
            name=f"wheel_{name}",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0, 1, 0],
            damping=0.05,
            armature=r.wheel_armature_kgm2,
        )
        wb.add_geom(
            name=f"wheel_{name}",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[r.wheel_radius_m, 0, 0],
            mass=r.wheel_mass_kg,
            contype=1,
            conaffinity=0,
            group=GROUP_ROBOT,
            condim=1,
            solmix=1e-6,
            rgba=[0.1, 0.1, 0.1, 1.0],
        )
        act = spec.add_actuator(
            name=f"motor_{name}", target=f"wheel_{name}", trntype=mujoco.mjtTrn.mjTRN_JOINT
        )
        act.set_to_velocity(kv=r.wheel_gain)
        act.ctrlrange = [-max_wheel_speed, max_wheel_speed]
        act.ctrllimited = True
        act.forcerange = [-r.wheel_torque_limit_nm, r.wheel_torque_limit_nm]
        act.forcelimited = True
    spec.add_sensor(
        name="accel",
        type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname="imu",
    )
    spec.add_sensor(
        name="gyro",
        type=mujoco.mjtSensor.mjSENS_GYRO,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname="imu",
    )
    model = spec.compile()

    def gid(name: str) -> int:
        return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name))

    base_id = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base"))
    jid = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "base_free"))
    acts = tuple(
        int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"motor_{n}"))
        for n, _, _ in corners
    )
    wb_ids = [
        int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"wheel_{n}")) for n, _, _ in corners
    ]
    wg_ids = [gid(f"wheel_{n}") for n, _, _ in corners]
    friction = [0.0] * model.ngeom
    for gt in p.grounds:
        g = gid(f"ground_{gt.name}")
        if g >= 0:
            friction[g] = gt.friction
    sens_a = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "accel"))
    sens_g = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "gyro"))
    return BuiltModel(
        model=model,
        base_body=base_id,
        base_qpos=int(model.jnt_qposadr[jid]),
        base_qvel=int(model.jnt_dofadr[jid]),
        wheel_actuators=(acts[0], acts[1], acts[2], acts[3]),
        accel_adr=int(model.sensor_adr[sens_a]),
        gyro_adr=int(model.sensor_adr[sens_g]),
        imu_site=int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "imu")),
        lidar_site=int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "lidar")),
        ray_ground_geoms=tuple(gid(n) for n in ground_geoms),
        ray_vegetation_geoms=tuple(gid(n) for n in veg_geoms),
        robot_geoms=tuple(gid(n) for n in ["chassis"] + [f"wheel_{c[0]}" for c in corners]),
        wheel_bodies=(wb_ids[0], wb_ids[1], wb_ids[2], wb_ids[3]),
        wheel_geoms=(wg_ids[0], wg_ids[1], wg_ids[2], wg_ids[3]),
        ground_friction=tuple(friction),
    )
