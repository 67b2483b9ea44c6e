"""The physics simulator: a Husky-like robot on generated unstructured terrain (MuJoCo).

    from arte.sim import make_world
    world = make_world("env2", "online", seed=0)
    out = world.step((0.8, 0.0))          # (v_mps, omega_radps) held for one control period
    out.imu, out.scan, out.odom_poses, out.odom    # what a robot has: feed these to ARTE
    out.true_pose, out.done, out.reason           # truth: scores only

Parts (as dm_control splits them): physics.py (MuJoCo, forces, truth), sensors.py (Lidar, Imu,
Odometry), tasks.py (GoToGoal, Roam), world.py (SimWorld, which satisfies arte.core.World).
Depends on arte.core only (and mujoco, scipy, numba). See docs/sim.md.
"""

from arte.sim.config import ImuConfig, LidarConfig, OdomConfig, SimConfig, SimRobot
from arte.sim.envs import CONDITIONS, ENVIRONMENTS, EnvDefinition, get_env, make_world
from arte.sim.physics import Physics
from arte.sim.sensors import Imu, Lidar, Odometry, Scan
from arte.sim.tasks import TASKS, GoToGoal, Roam, Task
from arte.sim.terrain import (
    GroundType,
    Patch,
    Rock,
    RockField,
    Terrain,
    TerrainParams,
    VegetationType,
    generate_terrain,
    reachable,
)
from arte.sim.world import SimStats, SimWorld, StepResult

__all__ = [
    "CONDITIONS",
    "ENVIRONMENTS",
    "TASKS",
    "EnvDefinition",
    "GoToGoal",
    "GroundType",
    "Imu",
    "ImuConfig",
    "Lidar",
    "LidarConfig",
    "OdomConfig",
    "Odometry",
    "Patch",
    "Physics",
    "Roam",
    "Rock",
    "RockField",
    "Scan",
    "SimConfig",
    "SimRobot",
    "SimStats",
    "SimWorld",
    "StepResult",
    "Task",
    "Terrain",
    "TerrainParams",
    "VegetationType",
    "generate_terrain",
    "get_env",
    "make_world",
    "reachable",
]
