"""ARTE from scan to command in the library alone: no study, no `arte.experiments`.

    python examples/scan_to_command.py [--env env2] [--seconds 40] [--warmup 25]

1. A simulated robot stands in one of the Table II worlds (`arte.sim`: what a robot has,
   odometry, IMU, the scan in the LiDAR frame; the true pose only prints the distance left).
2. **Scan -> map -> sample**: `Arte` in Mean mode (no model yet) maps each scan and pairs the
   patch the LiDAR saw with the felt cost C_r the IMU measured when the wheels crossed it,
   while `Drive` plans (RRTx) and tracks (MPPI) on the Mean costmap, `--warmup` seconds.
3. **Learner**: the Off model is trained on those samples (`train_offline`), and ARTE with ERU
   starts from it, learning online from every new sample.
4. **Costmap -> plan -> command**: each cycle's costmap is fused into `Drive`'s global map,
   RRTx replans, MPPI gives (v, omega), for `--seconds` more.

It prints what each stage made. A real robot replaces `world.step` with its sensors and its
motor command; `arte ros` (docs/ros.md) does exactly this loop as a node.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from arte.pipeline import Arte, ArteConfig, configure_threads, train_offline
from arte.planning.navigator import LoopConfig
from arte.runners.drive import Drive
from arte.sim import make_world


def odom_goal(world) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """The mission's goal in the odometry frame (the robot starts at its origin)."""
    gx, gy = world.goal
    g = world.odom_origin.inverse().transform_points(np.array([[gx, gy, 0.0]]))[0]
    return float(g[0]), float(g[1])


def drive_for(world, arte: Arte, drive: Drive, seconds: float) -> dict[str, float]:  # type: ignore[no-untyped-def]
    """Scan -> costmap -> plan -> command for `seconds` of simulated time (or to the goal)."""
    t_end = world.time_s + seconds
    cmd, fused, moved = (0.0, 0.0), 0, 0.0
    last = None
    while world.time_s < t_end:
        out = world.step(cmd)  # one control period of the robot
        res = arte.process(
            pose=out.odom_poses, imu=out.imu, scan=out.scan, extrinsic=world.lidar_extrinsic
        )
        fused += drive.take(arte, res)  # the new local costmap into the planner's global map
        if arte.costmap is not None:  # plan and track once there is a costmap
            p = out.odom
            cmd = drive.step(out.time_s, (float(p.position[0]), float(p.position[1]), p.yaw_rad))
        xy = np.array(out.odom.position[:2], dtype=float)
        moved += 0.0 if last is None else float(np.hypot(*(xy - last)))
        last = xy
        if out.done:
            break
    gx, gy = world.goal
    left = math.hypot(world.pose.position[0] - gx, world.pose.position[1] - gy)
    return {"fused": fused, "moved_m": moved, "goal_left_m": left, "path_points": len(drive.path())}


def main(argv: list[str] | None = None) -> dict[str, float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="env2")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--warmup", type=float, default=25.0, help="seconds in Mean mode")
    ap.add_argument("--seconds", type=float, default=40.0, help="seconds with ERU")
    a = ap.parse_args(argv)

    world = make_world(a.env, "online", a.seed)
    robot = world.robot.geometry()
    goal = odom_goal(world)

    # 2. scan -> map -> sample, on the Mean costmap (no model needed)
    mean_cfg = ArteConfig(method="mean", seed=a.seed, robot=robot)
    configure_threads(mean_cfg)
    mean = Arte(mean_cfg)
    drive = Drive(goal, robot, LoopConfig(), seed=a.seed)
    warm = drive_for(world, mean, drive, a.warmup)
    samples = mean.recent_samples()
    mean.close()
    print(f"Mean: {warm['moved_m']:.1f} m driven, {len(samples)} samples (patch, C_r)")

    # 3. the learner: the Off model from those samples, ERU from it
    cfg = ArteConfig(method="eru", seed=a.seed, robot=robot)
    off = train_offline(samples, cfg)
    arte = Arte(cfg, off)  # maps anew from the next scan; the planner keeps its global map

    # 4. costmap -> plan -> command, learning online
    res = drive_for(world, arte, drive, a.seconds)
    res.update(samples=len(samples), learned_samples=arte.samples_seen, steps=arte.step_count)
    print(
        f"ERU: {res['moved_m']:.1f} m more, {arte.samples_seen} samples learned in "
        f"{arte.step_count} steps, {res['fused']} costmaps fused, a path of "
        f"{res['path_points']} points, {res['goal_left_m']:.1f} m to the goal"
    )
    arte.close()
    return res


if __name__ == "__main__":
    main()
