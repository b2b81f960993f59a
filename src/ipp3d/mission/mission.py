"""One mission, step by step: move, sense, fuse, update the GP, reward, rebuild the graph.

:class:`Mission` owns the sensor bound to the true world (any
:class:`~ipp3d.sensing.base.Sensor`; by default the model ``config.sensor`` names), the
belief map, the GP and the current dynamic graph. Call :meth:`Mission.step` with a node
index of :attr:`Mission.graph` (graph planners and RL agents) or :meth:`Mission.fly_to`
with any pose (scripted paths).

A mission flown on a robot's own data (:meth:`Mission.on_robot`) has no true world and no
sensor: its caller fuses the robot's photos into :attr:`Mission.belief` and hands their
poses and target counts to :meth:`Mission.advance`, the part of a step after sensing that
a simulated step runs as well (the GP, the budget, the schedule and the next graph).
"""

from __future__ import annotations

import itertools
import time
from typing import NamedTuple

import numpy as np

from ipp3d.belief.gp import IncrementalGP
from ipp3d.belief.occupancy import BeliefMap
from ipp3d.errors import ConfigError, IllegalActionError
from ipp3d.graph.builders import make_graph_builder
from ipp3d.graph.costs import BUDGET_EPS, action_cost, turn_costs
from ipp3d.graph.dynamic_graph import DynamicGraph
from ipp3d.graph.view import ViewVolume
from ipp3d.mission.config import MissionConfig
from ipp3d.mission.localisation import PoseDrift
from ipp3d.mission.reward import Reward, combine, high_interest, workspace_actions
from ipp3d.mission.schedule import LegPhotos, leg_photos, leg_shot_poses, photos_along
from ipp3d.sensing.base import Sensor
from ipp3d.sensing.models import make_sensor
from ipp3d.world.metric import metres_per_unit
from ipp3d.world.pose import Pose, wrap_yaw
from ipp3d.world.traversal import segment_blocked, traversal_buffer
from ipp3d.world.voxels import FREE
from ipp3d.world.workspace import Workspace
from ipp3d.world.world import World


class StepTiming(NamedTuple):
    """Wall-clock seconds spent in each part of the last step."""

    sense: float
    """Sensing and belief fusion of all observations of the step."""
    gp_update: float
    graph: float
    """Sampling and reachability of the new dynamic graph."""
    gp_predict: float
    """GP mean and variance on the new candidate actions."""
    reward: float


class StepResult(NamedTuple):
    """The outcome of one executed action."""

    reward: Reward
    new_targets: int
    cost: float
    collided: bool
    n_observations: int
    done: bool


class Photo(NamedTuple):
    """One photo as the GP sees it: where it was taken and how many targets it saw."""

    pose: Pose
    n_targets: int
    """Targets seen in the photo, new or not (each counted once)."""


class Mission:
    """A single informative-path-planning mission in a known true world.

    ``sensor`` replaces the model that ``config.sensor`` names (it must be bound to
    ``world``); the mission only calls its ``observe``. :meth:`on_robot` makes a mission
    without a world, advanced with a robot's photos.
    """

    drift: PoseDrift | None
    """The believed pose's drift from the true one (``localisation``), else None."""

    def __init__(
        self,
        world: World,
        config: MissionConfig | None = None,
        seed: int | np.random.SeedSequence = 0,
        budget: float | None = None,
        sensor: Sensor | None = None,
    ) -> None:
        # a metric graph.margin becomes voxels of this world
        config = (config or MissionConfig()).for_workspace(world.workspace)
        if sensor is not None and not isinstance(sensor, Sensor):
            raise ConfigError(
                f"sensor must have an observe(pose, belief) method, got {type(sensor).__name__}"
            )
        self._world: World | None = world
        self.discovered = np.zeros(world.n_targets, dtype=np.bool_)
        self._setup(
            config,
            world.workspace,
            world.scenario.start,
            world.scenario.expected_targets,
            budget,
            seed,
        )
        self.sensor: Sensor | None = (
            sensor if sensor is not None else make_sensor(config.sensor, world, self.rng)
        )
        if config.localisation.enabled:
            if not hasattr(self.sensor, "observe_from"):
                raise ConfigError(
                    "localisation: pose drift needs a sensor that maps from a believed pose "
                    "(sensor.model=rendered)"
                )
            self.drift = PoseDrift(
                config.localisation,
                metres_per_unit(world.scenario),
                self.rng,
                world.workspace.upper,
            )
            if config.localisation.clearance_sigmas > 0 and config.graph.kind != "dynamic":
                raise ConfigError(
                    "localisation.clearance_sigmas needs the dynamic graph (graph.kind: dynamic)"
                )
        scan: list[Photo] = []
        if config.initial_scan:
            pose = self.pose
            scan, _ = self._sense([Pose(pose.x, pose.y, pose.z, y) for y in config.graph.yaws])
        self._begin(scan)

    @classmethod
    def on_robot(
        cls,
        config: MissionConfig,
        belief: BeliefMap,
        start: Pose,
        expected_targets: float,
        photos: list[Photo],
        seed: int | np.random.SeedSequence = 0,
        budget: float | None = None,
    ) -> Mission:
        """A mission without a true world, starting at ``start`` after ``photos``.

        ``belief`` holds what the robot's photos saw (its caller fuses them, see
        :mod:`ipp3d.online`); here the photos enter the GP, as a simulated mission's
        initial scan does. Steps are :meth:`advance` calls.
        """
        self = cls.__new__(cls)
        self._world = None
        self.sensor = None
        self.discovered = np.zeros(0, dtype=np.bool_)
        self._setup(config, belief.workspace, start, expected_targets, budget, seed)
        self.belief = belief
        self._begin(photos)
        return self

    def _setup(
        self,
        config: MissionConfig,
        res: Workspace,
        start: Pose,
        expected_targets: float,
        budget: float | None,
        seed: int | np.random.SeedSequence,
    ) -> None:
        """The state every mission starts with (belief, GP, budget, schedule, builders)."""
        self.config = config
        self.budget = float(budget if budget is not None else config.budget)
        if not self.budget > 0:
            raise ConfigError(f"budget must be > 0, got {self.budget}")
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        self.rng = np.random.default_rng(ss)
        self.belief = BeliefMap(res)
        self.gp = IncrementalGP(config.gp)
        self.drift = None
        self.graph_builder = make_graph_builder(config.graph, res)
        self.view_volume = (
            ViewVolume(config.sensor, res, config.graph.yaws) if config.graph.view_feature else None
        )
        """Counts the unknown voxels of a node's view (``graph.view_feature``), else None."""
        self.graph_view: np.ndarray | None = None
        """Unknown-view fraction of every node of :attr:`graph` (None without the feature)."""
        self._buf = traversal_buffer(res)
        self.expected_targets = expected_targets
        self.pose = start
        self.budget_used = 0.0
        self.steps = 0
        self.collisions = 0
        self.path: list[Pose] = [self.pose]
        self.true_path: list[Pose] = [self.pose]
        """Where the robot really flew (the same as ``path`` without pose drift)."""
        self.false_detections = 0
        """Detections that matched no true target (sensors with a detector)."""
        self.observation_poses: list[Pose] = []
        self._residual = 0.0
        self._ws_actions = (
            workspace_actions(config.reward.workspace_grid, config.graph.yaws, res.extent)
            if config.reward.trace_set == "workspace"
            else None
        )
        self.last_timing = StepTiming(0.0, 0.0, 0.0, 0.0, 0.0)

    def _begin(self, photos: list[Photo]) -> None:
        """The GP on the start's photos, then the first graph."""
        if photos:
            self.gp.add(*self._gp_data(photos))
        self.observation_poses.extend(p.pose for p in photos)
        if self._ws_actions is not None:
            self._ws_mean, self._ws_var = self.gp.predict(self._ws_actions)
        self._refresh_graph()

    # -- state ---------------------------------------------------------------------------
    @property
    def world(self) -> World:
        """The true world (a mission :meth:`on_robot` has none)."""
        if self._world is None:
            raise IllegalActionError("a mission flown on a robot's data has no true world")
        return self._world

    @property
    def camera(self) -> Sensor:
        """The mission's sensor (the name from when it was always the camera)."""
        return self._sensor()

    def _sensor(self) -> Sensor:
        if self.sensor is None:
            raise IllegalActionError(
                "a mission flown on a robot's data has no sensor: advance it with the "
                "robot's photos (Mission.advance)"
            )
        return self.sensor

    @property
    def remaining_budget(self) -> float:
        """Budget left to spend."""
        return max(self.budget - self.budget_used, 0.0)

    @property
    def targets_found(self) -> int:
        """Number of distinct targets discovered so far."""
        return int(np.count_nonzero(self.discovered))

    @property
    def discovered_pct(self) -> float:
        """Percentage of the world's targets discovered."""
        n = self.discovered.shape[0]
        return 100.0 * self.targets_found / n if n else 0.0

    @property
    def truncated(self) -> bool:
        """The step limit has been reached."""
        return self.steps >= self.config.max_steps

    @property
    def terminated(self) -> bool:
        """No legal action remains in the current graph (typically: budget spent)."""
        return not bool(self.graph.legal.any())

    @property
    def done(self) -> bool:
        """The mission is over (terminated or truncated)."""
        return self.terminated or self.truncated

    # -- acting --------------------------------------------------------------------------
    def step(self, node: int) -> StepResult:
        """Execute node ``node`` of the current dynamic graph."""
        node = int(node)
        if not 0 <= node < self.graph.legal.shape[0] or not self.graph.legal[node]:
            raise IllegalActionError(f"node {node} is not a legal action of the current graph")
        if self.truncated:
            raise IllegalActionError("the mission is over: step limit reached")
        target = Pose(*(float(v) for v in self.graph.poses[node]))
        return self._execute(target, float(self.graph.cost[node]))

    def fly_to(self, pose: Pose) -> StepResult:
        """Fly straight to ``pose`` (no obstacle avoidance), stopping early if the budget ends.

        The yaw turn is paid first; if the rest of the budget cannot cover the whole
        segment the robot flies the affordable part and the mission ends there.
        """
        if self.truncated:
            raise IllegalActionError("the mission is over: step limit reached")
        return self._execute(*self.affordable(pose))

    def affordable(self, pose: Pose) -> tuple[Pose, float]:
        """Where flying straight to ``pose`` ends, and its cost (see :meth:`fly_to`)."""
        pose = Pose(pose.x, pose.y, pose.z, wrap_yaw(pose.yaw))
        cost = action_cost(self.pose, pose, self.config.graph.yaw_cost)
        remaining = self.remaining_budget
        if cost > remaining:
            turn = float(turn_costs(self.pose.yaw, pose.yaw, self.config.graph.yaw_cost))
            if turn > remaining:  # cannot afford the turn: keep the current yaw
                pose = Pose(pose.x, pose.y, pose.z, self.pose.yaw)
                turn = 0.0
            a, b = self.pose.position, pose.position
            length = float(np.linalg.norm(b - a))
            frac = (remaining - turn) / length if length > 0 else 0.0
            p = a + min(frac, 1.0) * (b - a)
            pose = Pose(float(p[0]), float(p[1]), float(p[2]), pose.yaw)
            cost = remaining
        return pose, cost

    def _execute(self, target: Pose, cost: float) -> StepResult:
        if self._world is None:
            raise IllegalActionError(
                "a mission flown on a robot's data has no simulated flight: advance it "
                "with the robot's photos (Mission.advance)"
            )
        a, b = self.pose.position, target.position
        shots = self.leg_shots(target)
        if self.drift is None:
            collided = bool(
                segment_blocked(
                    self._world.labels, self._world.workspace.scale, a, b, FREE, self._buf
                )
            )
            true_shots = None
            self.true_path.append(target)
        else:
            true_shots, collided = self._drift_along(a, shots, target)
        found_before = self.targets_found
        photos, t_sense = self._sense(shots, true_shots)
        new_targets = self.targets_found - found_before
        return self.advance(target, cost, photos, collided, new_targets, t_sense)

    def advance(
        self,
        target: Pose,
        cost: float,
        photos: list[Photo],
        collided: bool = False,
        new_targets: int = 0,
        t_sense: float = 0.0,
    ) -> StepResult:
        """End the step to ``target`` that cost ``cost``, once its ``photos`` are in the
        belief: condition the GP on them, reward, pay the budget, build the next graph.

        A simulated step (:meth:`step`, :meth:`fly_to`) senses and then calls this; a
        robot's step calls it with the robot's photos, after :meth:`leg_shots`.
        """
        before_mean, before_var = self._trace_set_before()
        t1 = time.perf_counter()
        self.gp.add(*self._gp_data(photos))
        self.observation_poses.extend(p.pose for p in photos)
        t2 = time.perf_counter()
        reward = self._reward(before_mean, before_var, new_targets, observed=bool(photos))
        t3 = time.perf_counter()
        self.pose = target
        self.budget_used = min(self.budget_used + cost, self.budget)
        if self.budget - self.budget_used < BUDGET_EPS:
            self.budget_used = self.budget
        self.steps += 1
        self.collisions += int(collided)
        self.path.append(target)
        t_graph, t_pred = self._refresh_graph()
        self.last_timing = StepTiming(t_sense, t2 - t1, t_graph, t_pred, t3 - t2)
        return StepResult(reward, new_targets, cost, collided, len(photos), self.done)

    def takes_photo(self, poses: np.ndarray) -> np.ndarray:
        """Whether flying to each of ``poses`` (``n x 4``) from here takes at least one photo.

        With ``arrival_shot`` every action does (a turn included). Without it (the paper's
        schedule) photos fall every ``obs_interval`` of travel, continuing the earlier
        legs: a turn in place, or a leg too short to reach the next photo point, takes none.
        """
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4)
        length = np.linalg.norm(poses[:, :3] - self.pose.position, axis=1)
        return self.photos_along(length[:, None])[:, 0]

    def photos_along(self, lengths: np.ndarray) -> np.ndarray:
        """Whether each leg of chains of legs flown from here takes at least one photo.

        ``lengths`` is ``P x H``: chain ``p`` flies legs of ``lengths[p, 0]``, then
        ``lengths[p, 1]`` and so on (0 is a turn in place). The schedule is
        :meth:`takes_photo`'s, with the travel carried over from leg to leg.
        """
        return photos_along(
            self._residual, lengths, self.config.obs_interval, self.config.arrival_shot
        )

    def photo_points(self, poses: np.ndarray) -> LegPhotos:
        """Where flying from here to each of ``poses`` (``n x 4``) would photograph
        (:func:`~ipp3d.mission.schedule.leg_photos` with this mission's residual)."""
        return leg_photos(
            self.pose.position,
            self._residual,
            poses,
            self.config.obs_interval,
            self.config.arrival_shot,
        )

    def view_of(self, graph: DynamicGraph) -> np.ndarray | None:
        """The unknown-view fraction of ``graph``'s nodes in the belief now (padding 0), or
        None when the mission has no view feature (``graph.view_feature``)."""
        if self.view_volume is None:
            return None
        view = np.zeros(graph.poses.shape[0])
        n = graph.n_valid
        view[:n] = self.view_volume.unknown_fraction(self.belief.labels, graph.poses[:n])
        return view

    # -- internals -----------------------------------------------------------------------
    def leg_shots(self, target: Pose) -> list[Pose]:
        """Where the leg from here to ``target`` observes (:mod:`ipp3d.mission.schedule`):
        every ``obs_interval`` of travel continuing the earlier legs, plus the arrival with
        ``arrival_shot``. Advances the schedule: call it once per flown leg."""
        shots, self._residual = leg_shot_poses(
            self.pose.position,
            target,
            self._residual,
            self.config.obs_interval,
            self.config.arrival_shot,
        )
        return shots

    def _drift_along(
        self, a: np.ndarray, shots: list[Pose], target: Pose
    ) -> tuple[list[Pose], bool]:
        """Advance the pose drift along a leg: the true pose of every shot, and whether
        the true path (through the shots' true positions) hits something."""
        drift = self.drift
        assert drift is not None
        points = [np.clip(a + drift.offset, 0.0, 1.0)]
        prev = a
        true_shots: list[Pose] = []
        for shot in shots:
            drift.fly(shot.position - prev)
            prev = shot.position
            true_shots.append(drift.true_pose(shot))
            points.append(true_shots[-1].position)
        drift.fly(target.position - prev)
        end = drift.true_pose(target)
        points.append(end.position)
        self.true_path.append(end)
        labels, scale = self.world.labels, self.world.workspace.scale
        collided = any(
            segment_blocked(labels, scale, p, q, FREE, self._buf)
            for p, q in itertools.pairwise(points)
        )
        return true_shots, bool(collided)

    def _sense(
        self, shots: list[Pose], true_shots: list[Pose] | None = None
    ) -> tuple[list[Photo], float]:
        """Photograph the world from ``shots`` (believed poses; ``true_shots``: where the
        robot really is, with pose drift); the sensor writes the belief. A photo's target
        count is what the robot thinks it saw
        (:attr:`~ipp3d.sensing.base.Reading.n_detections`)."""
        t = time.perf_counter()
        sensor = self._sensor()
        photos = []
        for i, shot in enumerate(shots):
            if true_shots is None:
                reading = sensor.observe(shot, self.belief.labels)
            else:
                observe_from = sensor.observe_from  # type: ignore[attr-defined]
                reading = observe_from(true_shots[i], shot, self.belief.labels)
            self.discovered[reading.visible] = True
            self.false_detections += reading.false_detections
            photos.append(Photo(shot, reading.n_detections))
        return photos, time.perf_counter() - t

    def _gp_data(self, photos: list[Photo]) -> tuple[np.ndarray, np.ndarray]:
        """The GP's training actions and utilities (targets seen per expected target)."""
        actions = np.empty((len(photos), 4))
        utilities = np.empty(len(photos))
        for i, photo in enumerate(photos):
            actions[i] = photo.pose
            utilities[i] = photo.n_targets / self.expected_targets
        return actions, utilities

    def _trace_set_before(self) -> tuple[np.ndarray, np.ndarray]:
        """GP mean/variance of the actions Â is drawn from, before this step's data."""
        if self._ws_actions is not None:
            return self._ws_mean, self._ws_var
        valid = self.graph.valid
        return self.graph_mean[valid], self.graph_var[valid]

    def _reward(
        self, mean: np.ndarray, var: np.ndarray, new_targets: int, observed: bool
    ) -> Reward:
        """The step's reward; a step without observations leaves the GP, so r_e is 0."""
        rc = self.config.reward
        in_set = high_interest(mean, var, rc)
        before = float(var[in_set].sum())
        if not observed:
            after = before
        elif self._ws_actions is not None:
            self._ws_mean, self._ws_var = self.gp.predict(self._ws_actions)
            after = float(self._ws_var[in_set].sum())
        elif in_set.any():
            actions = self.graph.poses[self.graph.valid][in_set]
            after = float(self.gp.predict_var(actions).sum())
        else:
            after = 0.0
        return combine(before, after, new_targets, int(in_set.sum()), rc)

    def _refresh_graph(self) -> tuple[float, float]:
        t0 = time.perf_counter()
        if self.drift is not None and self.config.localisation.clearance_sigmas > 0:
            voxels_per_m = self.world.workspace.scale / float(self.drift.scale.min())
            extra = self.drift.clearance_voxels(voxels_per_m)
            self.graph_builder.set_extra_margin(extra)  # type: ignore[attr-defined]
        self.graph: DynamicGraph = self.graph_builder.build(
            self.belief.labels, self.pose, self.remaining_budget, self.rng
        )
        t1 = time.perf_counter()
        n = self.graph.n_valid
        mean = np.zeros(self.graph.poses.shape[0])
        var = np.zeros(self.graph.poses.shape[0])
        mean[:n], var[:n] = self.gp.predict(self.graph.poses[:n])
        self.graph_mean, self.graph_var = mean, var
        self.graph_view = self.view_of(self.graph)
        t2 = time.perf_counter()
        self.last_graph_s = t2 - t0
        return t1 - t0, t2 - t1
