"""The simulator in a robot's place: its camera's photos as a robot would report them.

:class:`RecordingSensor` wraps a simulated sensor and keeps every photo as the voxels it
saw (fused into the belief with :func:`~ipp3d.belief.occupancy.fuse_labels`, the fusion
the online planner applies to a robot's photos) and the targets it saw.
:func:`robot_observation` turns such a photo into robot terms: the camera pose in
metres, the occupied voxels as hit points, the free voxels as free points and each
target as a detected 3-D point. :class:`SimulatedRobot` flies to the waypoints it is
given on the mission config's photo schedule and reports its photos that way: it is how
the online planner, the planner service and their tests fly a simulated world.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ipp3d.belief.occupancy import fuse_labels
from ipp3d.mission.config import MissionConfig
from ipp3d.mission.mission import Mission
from ipp3d.mission.schedule import leg_shot_poses
from ipp3d.online.api import RobotPhoto, Waypoint
from ipp3d.online.fusion import PhotoVoxels
from ipp3d.online.mcap_log import FlightInfo, FlightLog
from ipp3d.online.messages import Detections, Observation, RobotPose, Workspace
from ipp3d.sensing.base import Reading, Sensor
from ipp3d.sensing.models import make_sensor
from ipp3d.world.pose import Pose
from ipp3d.world.voxels import FREE, UNKNOWN, voxel_centre
from ipp3d.world.world import World

if TYPE_CHECKING:
    from ipp3d.sensing.rendered import Frame

UNIT_WORKSPACE = Workspace((0.0, 0.0, 0.0), 1.0)
"""The simulator's own frame: the unit cube, one metre per workspace unit."""
PHOTO_PERIOD_S = 0.1
"""Seconds between two photos of a simulated robot (its clock: the stamps it reports)."""


class SimPhoto(NamedTuple):
    """One simulated photo: its pose (unit cube), the voxels it saw, the targets it saw."""

    pose: Pose
    seen: PhotoVoxels
    targets: np.ndarray
    """``N x 3`` unit-cube positions of the targets seen (each once)."""


class RecordingSensor:
    """A simulated sensor that keeps each photo (:attr:`photos`) and fuses it into the
    belief as a voxel list; the belief ends as the wrapped sensor alone would leave it.

    A :class:`~ipp3d.sensing.base.Sensor`: pass it to
    :class:`~ipp3d.mission.Mission` (``sensor=``) to record a simulated mission.
    """

    def __init__(self, sensor: Sensor, world: World) -> None:
        self.sensor = sensor
        self.world = world
        self._scratch = np.zeros(world.labels.shape, dtype=np.uint8)
        self.photos: list[SimPhoto] = []

    def observe(self, pose: Pose, belief: np.ndarray) -> Reading:
        """Take one shot with the wrapped sensor, keep it, fuse it into ``belief``."""
        reading = self.sensor.observe(pose, self._scratch)
        flat = self._scratch.reshape(-1)
        voxels = np.flatnonzero(flat)
        labels = flat[voxels].copy()
        flat[voxels] = UNKNOWN
        fuse_labels(belief, voxels, labels)
        targets = self.world.targets[reading.visible]
        self.photos.append(SimPhoto(pose, PhotoVoxels(voxels, labels), targets))
        return reading

    @property
    def last_frame(self) -> Frame | None:
        """The wrapped sensor's last images (None for a sensor that renders none)."""
        return getattr(self.sensor, "last_frame", None)

    def take(self) -> list[SimPhoto]:
        """The photos kept since the last call (and forget them)."""
        photos, self.photos = self.photos, []
        return photos


def robot_observation(
    photo: SimPhoto, resolution: int, workspace: Workspace, stamp: float
) -> Observation:
    """A simulated photo in robot terms: the camera pose (metres), hits at the centres of
    the occupied voxels, free points at those of the free voxels, the targets detected."""
    flat = photo.seen.voxels
    idx = np.stack(np.unravel_index(flat, (resolution,) * 3), axis=1)
    centres = workspace.to_metres(voxel_centre(idx, resolution))
    free = photo.seen.labels == FREE
    p = workspace.to_metres(photo.pose.position)
    return Observation(
        RobotPose(float(p[0]), float(p[1]), float(p[2]), photo.pose.yaw, stamp),
        points=centres[~free],
        free_points=centres[free],
        detections=Detections(points=workspace.to_metres(photo.targets.reshape(-1, 3))),
    )


class SimulatedRobot:
    """A simulated world flown like a robot: it flies straight to each waypoint it is
    given and photographs the true world on the config's photo schedule (the
    simulator's :meth:`~ipp3d.mission.Mission.leg_shots`), reporting robot terms."""

    def __init__(
        self,
        world: World,
        config: MissionConfig | None = None,
        workspace: Workspace = UNIT_WORKSPACE,
        sensor: Sensor | None = None,
    ) -> None:
        self.config = config = config or MissionConfig()
        self.world = world
        self.workspace = workspace
        self.sensor = RecordingSensor(
            sensor if sensor is not None else make_sensor(config.sensor, world), world
        )
        self._belief = np.zeros(world.labels.shape, dtype=np.uint8)
        self._pose = world.scenario.start
        self._residual = 0.0
        self.clock = 0.0
        """The robot's time (seconds): :data:`PHOTO_PERIOD_S` per photo."""

    @property
    def pose(self) -> RobotPose:
        """Where the robot is now (metres)."""
        p = self.workspace.to_metres(self._pose.position)
        return RobotPose(float(p[0]), float(p[1]), float(p[2]), self._pose.yaw, self.clock)

    def initial_scan(self) -> list[Observation]:
        """One photo at the start in every yaw of the graph (with ``initial_scan``)."""
        if not self.config.initial_scan:
            return []
        p = self._pose
        return self._photograph([Pose(p.x, p.y, p.z, y) for y in self.config.graph.yaws])

    def fly_to(self, waypoint: RobotPose) -> list[Observation]:
        """Fly straight to ``waypoint``; the photos taken on the way, in order."""
        u = self.workspace.to_unit(waypoint.position)
        target = Pose(float(u[0]), float(u[1]), float(u[2]), waypoint.yaw)
        shots, self._residual = leg_shot_poses(
            self._pose.position,
            target,
            self._residual,
            self.config.obs_interval,
            self.config.arrival_shot,
        )
        self._pose = target
        return self._photograph(shots)

    def _photograph(self, shots: list[Pose]) -> list[Observation]:
        out = []
        for shot in shots:
            self.clock += PHOTO_PERIOD_S
            self.sensor.observe(shot, self._belief)
            (photo,) = self.sensor.take()
            res = self.world.cube_resolution("the simulated robot")
            out.append(robot_observation(photo, res, self.workspace, self.clock))
        return out


class SimulatedFlightRecorder:
    """Logs a simulated mission in robot terms, as the online planner logs a flight.

    Fly the mission with ``sensor`` (a :class:`RecordingSensor`) and call :meth:`on_step`
    after the start and after every step (``run_mission``'s ``on_step``): it writes the
    photos the step took, the waypoint that step flew to, and the decision state after
    it, on the robot's clock (:data:`PHOTO_PERIOD_S` per photo).
    """

    def __init__(self, log: FlightLog, sensor: RecordingSensor) -> None:
        self.log = log
        self.sensor = sensor
        self.workspace = log.info.workspace
        self.clock = 0.0
        self._decided: float | None = None
        self._budget_used = 0.0

    def _metres(self, pose: Pose, stamp: float) -> RobotPose:
        p = self.workspace.to_metres(pose.position)
        return RobotPose(float(p[0]), float(p[1]), float(p[2]), pose.yaw, stamp)

    def on_step(self, mission: Mission) -> None:
        """Record what happened since the last call."""
        side = self.workspace.side
        if self._decided is not None:  # the waypoint of the last decision: where it flew
            pose = self._metres(mission.path[-1], self._decided)
            cost = (mission.budget_used - self._budget_used) * side
            waypoint = Waypoint(
                pose, mission.remaining_budget * side, False, mission.steps - 1, cost
            )
            self.log.waypoint(waypoint, self._decided)
        for photo in self.sensor.take():
            self.clock += PHOTO_PERIOD_S
            targets = self.workspace.to_metres(photo.targets.reshape(-1, 3))
            self.log.photo(
                RobotPhoto(
                    self._metres(photo.pose, self.clock),
                    photo.pose,
                    photo.seen,
                    targets,
                    targets.shape[0],
                    None,
                )
            )
        self.log.decision(mission, self.clock, None)
        self._decided = self.clock
        self._budget_used = mission.budget_used


def simulated_flight_log(
    path: str | Path,
    world: World,
    config: MissionConfig,
    planner: str,
    options: dict[str, Any],
    seed: int,
) -> SimulatedFlightRecorder:
    """Start the log of a simulated mission flown with ``config`` (as flown: after the
    planner's ``mission_config``): fly it with the returned recorder's :attr:`sensor`
    and ``on_step``, then close (or abort) its :attr:`log`. The log's frame is the unit
    cube (:data:`UNIT_WORKSPACE`)."""
    sensor = RecordingSensor(make_sensor(config.sensor, world), world)
    info = FlightInfo(
        UNIT_WORKSPACE,
        world.cube_resolution("a simulated flight log"),
        world.scenario.expected_targets,
        config,
        seed,
        config.budget * UNIT_WORKSPACE.side,
        planner,
        dict(options),
        source="simulator",
    )
    return SimulatedFlightRecorder(FlightLog(path, info), sensor)
