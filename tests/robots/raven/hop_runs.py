"""Helpers of the hop tests: where the feet start, where each landing touchdown lands."""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def start_feet_x(run) -> list[float]:
    """World x (m) of every foot contact point at the run's start."""
    robot = run.robot
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, run.log.q[0])
    return [float(data.oMf[fid].translation[0]) for f in robot.feet for _, fid in f.points]


def landing_touchdowns(run) -> list[tuple[object, np.ndarray]]:
    """Every foot-point touchdown after the take-off, with the point's world position (m)
    at the first logged step at or after it."""
    robot, log = run.robot, run.log
    takeoff = run.summary.metrics.takeoff.takeoff_time_s
    data = robot.model.createData()
    frames = {(f.name, e.value): fid for f in robot.feet for e, fid in f.points}
    out = []
    for event in log.events_of("touchdown"):
        if event.time_s <= takeoff or (event.foot, event.element) not in frames:
            continue
        k = min(int(np.searchsorted(log.t, event.time_s)), len(log) - 1)
        pin.framesForwardKinematics(robot.model, data, log.q[k])
        out.append((event, data.oMf[frames[(event.foot, event.element)]].translation.copy()))
    return out
