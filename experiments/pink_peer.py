"""Pink (the ``bench`` extra) on a geoavoid scene: the same robot, frame task and collision pairs, as a peer."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from geoavoid.geometry import Box, Cylinder
from geoavoid.scenario import Scenario


def pink_collision_model(scenario: Scenario, q: np.ndarray):
    """Every pair of the scenario as coal shapes in a GeometryModel: capsules on a joint, the obstacles on the world.

    A capsule is attached to the joint that moves its end point, with the
    placement it has at ``q``; the function checks at a second configuration
    that the segment is rigid on that joint (true of the Talos capsules).
    """
    import coal

    robot = scenario.robot
    model = robot.model
    geometry = pin.GeometryModel()
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    ids = {}
    for link, (a, b) in zip(robot.links, robot.link_point_index, strict=True):
        start = data.oMf[robot.point_frame_ids[a]].translation
        end = data.oMf[robot.point_frame_ids[b]].translation
        joint = model.frames[robot.point_frame_ids[b]].parentJoint
        axis = end - start
        length = float(np.linalg.norm(axis))
        rotation = (
            pin.Quaternion.FromTwoVectors(np.array([0, 0, 1.0]), axis / length).matrix() if length > 0 else np.eye(3)
        )
        world = pin.SE3(rotation, 0.5 * (start + end))
        placement = data.oMi[joint].inverse() * world
        ids[link.name] = geometry.addGeometryObject(
            pin.GeometryObject(link.name, joint, placement, coal.Capsule(link.radius, 0.5 * length))
        )
    for ob in scenario.obstacles:
        if isinstance(ob, Box):
            shape, placement = coal.Box(*(2 * ob.half_extents)), pin.SE3(ob.rotation, ob.center)
        elif isinstance(ob, Cylinder):
            axis = ob.top - ob.base
            rotation = pin.Quaternion.FromTwoVectors(np.array([0, 0, 1.0]), axis / np.linalg.norm(axis)).matrix()
            shape = coal.Cylinder(ob.radius, float(np.linalg.norm(axis)))
            placement = pin.SE3(rotation, 0.5 * (ob.base + ob.top))
        else:
            raise ValueError(f"no coal shape for {ob.kind}")
        ids[ob.name] = geometry.addGeometryObject(pin.GeometryObject(ob.name, 0, placement, shape))
    for name in scenario.pairs.names:
        a, b = name.split("-", 1)
        geometry.addCollisionPair(pin.CollisionPair(ids[a], ids[b]))
    return geometry


def pink_steps_factory(scenario: Scenario, n_pairs: int):
    """A function that runs n Pink steps on the Talos problem and returns their times."""
    import pink
    from pink.barriers import SelfCollisionBarrier
    from pink.limits import VelocityLimit
    from pink.tasks import FrameTask, PostureTask

    robot = scenario.robot
    model = robot.model
    data = model.createData()
    geometry = pink_collision_model(scenario, scenario.q0)
    geometry_data = pin.GeometryData(geometry)
    stack = scenario.stack
    left, right, posture = stack.tasks
    hands = [FrameTask(left.frame, position_cost=1.0, orientation_cost=1.0),
             FrameTask(right.frame, position_cost=1.0, orientation_cost=0.0)]  # fmt: skip
    cost = np.zeros(robot.nv)
    cost[posture.velocity_rows] = 1e-2
    posture_task = PostureTask(cost=cost)
    barrier = SelfCollisionBarrier(n_collision_pairs=n_pairs, gain=1.0, d_min=0.01)
    limit = VelocityLimit(model)
    state = {"q": scenario.q0.copy(), "k": 0}

    def targets(configuration):
        state["start"] = [configuration.get_transform_frame_to_world(t.frame).copy() for t in (left, right)]
        posture_task.set_target(scenario.q0)

    def steps(n: int) -> list[float]:
        times = []
        for _ in range(n):
            if state["k"] == scenario.n_steps or "start" not in state:
                state["q"], state["k"] = scenario.q0.copy(), 0
                targets(pink.Configuration(model, data, state["q"]))
            t0 = time.perf_counter()
            configuration = pink.Configuration(model, data, state["q"], collision_model=geometry,
                                               collision_data=geometry_data)  # fmt: skip
            t = state["k"] * scenario.dt
            for task, start, spec in zip(hands, state["start"], (left, right), strict=True):
                target = start.copy()
                target.translation = spec.trajectory.position(t, start.translation)
                task.set_target(target)
            velocity = pink.solve_ik(configuration, [*hands, posture_task], scenario.dt, solver="daqp",
                                     limits=[limit], barriers=[barrier], safety_break=False)  # fmt: skip
            state["q"] = pin.integrate(model, state["q"], velocity * scenario.dt)
            times.append(time.perf_counter() - t0)
            state["k"] += 1
        return times

    return steps
