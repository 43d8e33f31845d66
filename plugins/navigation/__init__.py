"""What the navigation plugins (``hazard_map``, ``planner``, ``navigator``) say to each other and to
their users: the message types and the cost map's conventions (see ``costmap``), like a ROS
nav2_msgs package. Nothing here runs; the plugins are in their own folders.

    goal (PoseStamped) ──► navigator ── plan_request ──► planner ◄── costmap ── hazard_map ◄── scan, points
      cancel (NavCancel) ─┘   │  ▲                          │                     (TF: map → base_link, the SLAM's)
                              │  └──── plan_result ─────────┘
                              ├─► cmd_vel (TwistStamped) ──► rover_controller
                              └─► nav/status (NavStatus)
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from sojourn.core.message import Array, Message
from sojourn.plugins.navigation.costmap import (
    INSCRIBED, LETHAL, UNKNOWN, GridGeometry, from_occupancy, to_occupancy,
)
from sojourn.schemas import Header, Path, Pose2D, PoseStamped
from sojourn.schemas.nav import MapMetaData

__all__ = ["INSCRIBED", "LETHAL", "UNKNOWN", "GridGeometry", "HazardLayers", "NavCancel", "NavStatus",
           "PlanRequest", "PlanResult", "from_occupancy", "to_occupancy", "NAV_STATES", "FINAL_STATES"]

NavState = Literal["idle", "active", "succeeded", "failed", "cancelled"]
NAV_STATES: tuple[str, ...] = ("idle", "active", "succeeded", "failed", "cancelled")
FINAL_STATES: tuple[str, ...] = ("succeeded", "failed", "cancelled")


class NavStatus(Message):
    """Where the navigator is with its goal (Nav2's NavigateToPose feedback and result in one):
    published at every change and at a steady rate while a goal is active."""

    __type_name__ = "sojourn/NavStatus"
    header: Header = Field(default_factory=Header)
    state: NavState = "idle"
    goal_id: str = Field("", description="the navigator's name for the goal: goal-<n>, in order of arrival")
    goal: PoseStamped = Field(default_factory=PoseStamped, description="the goal as it was received")
    phase: str = Field("", description="what it is doing: waiting for a map, planning, driving, a recovery, ...")
    reason: str = Field("", description="why it failed or was cancelled; what it waits for")
    pose: Pose2D = Field(default_factory=Pose2D, description="the rover's estimated pose in the goal's frame")
    distance_remaining: float = Field(float("nan"), description="m along the plan; NaN without one")
    eta_s: float = Field(float("nan"), description="distance_remaining at the recent mean speed, s")
    elapsed_s: float = Field(0.0, description="since the goal was accepted, s")
    recoveries: int = Field(0, ge=0, description="recoveries run for this goal")


class NavCancel(Message):
    """Cancel a goal (empty ``goal_id``: whatever goal is active)."""

    __type_name__ = "sojourn/NavCancel"
    header: Header = Field(default_factory=Header)
    goal_id: str = ""


class PlanRequest(Message):
    """The navigator asks the planner to keep a plan to ``goal`` from the rover's pose, replanning
    as the map changes, until a request with ``active: false`` (or another goal) comes."""

    __type_name__ = "sojourn/PlanRequest"
    header: Header = Field(default_factory=Header)
    goal_id: str = ""
    goal: PoseStamped = Field(default_factory=PoseStamped, description="in the planner's frame (map)")
    active: bool = True
    clear_radius: float = Field(0.0, ge=0, description="a recovery: plan as if the cost map's hazards within "
                                "this radius of the rover were free (its own cells, a false obstacle)")
    replan: bool = Field(False, description="plan again at once, whatever the map")


class PlanResult(Message):
    """A plan (or why there is none) for one request, stamped with the time it was planned for."""

    __type_name__ = "sojourn/PlanResult"
    header: Header = Field(default_factory=Header)
    goal_id: str = ""
    ok: bool = False
    reason: str = Field("", description="why there is no plan: the goal is in a hazard, off the map, "
                        "unreachable, no map or pose yet")
    path: Path = Field(default_factory=Path)
    length_m: float = 0.0
    cost: float = Field(0.0, description="the path's integrated cost (free ground: its length in metres)")
    planning_ms: float = 0.0
    goal_offset_m: float = Field(0.0, ge=0, description="how far the plan's end lies from the requested goal: "
                                 "a goal too close to a hazard for the footprint is planned to the nearest cell "
                                 "within the planner's goal tolerance")
    trigger: str = Field("", description="why this plan was made: request, period, blocked, strayed, map")


class HazardLayers(Message):
    """The hazard map's raw layers, for plots and debugging (float32, H × W, NaN unknown), laid out as
    an OccupancyGrid (row 0 at the origin's y)."""

    __type_name__ = "sojourn/HazardLayers"
    header: Header = Field(default_factory=Header)
    info: MapMetaData
    height: Array("float32", None, None) = Field(description="top of the cell above the local ground plane, m")
    step: Array("float32", None, None) = Field(description="largest height difference to a neighbour, m")
    slope: Array("float32", None, None) = Field(description="local ground slope over the footprint, degrees")
    roughness: Array("float32", None, None) = Field(description="RMS residual of the footprint plane, m")
