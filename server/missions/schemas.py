from __future__ import annotations

import datetime as dt
from typing import Annotated, Any

import orjson
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StringConstraints,
    field_validator,
    model_validator,
)

from server.classes.schemas import Id
from server.core.pagination import Page
from server.missions.models import MissionKind
from server.missions.windows import Windows
from server.objectives.language import Objectives
from server.objectives.templates import BY_SLUG, TemplateSlug

MAX_DELAY_S = 86400.0
MAX_PARAMS_CHARS = 16_384
MAX_CLASSES = 200

Title = Annotated[str, StringConstraints(min_length=1, max_length=200, strip_whitespace=True)]
Description = Annotated[str, StringConstraints(max_length=20_000)]
Delay = Annotated[float, Field(ge=0, le=MAX_DELAY_S, allow_inf_nan=False, description="[s]")]
# below this, one frame of the largest size a line takes (a rover's 8 MiB picture) would need
# longer than a month to cross: a due time the line could not keep
MIN_BANDWIDTH_BPS = 100.0
MAX_PARAMS_DEPTH = 32
Bandwidth = Annotated[
    float,
    Field(ge=MIN_BANDWIDTH_BPS, le=1e10, allow_inf_nan=False, description="[bit/s], at least 100"),
]
Ttl = Annotated[float, Field(gt=0, le=30 * 86400, allow_inf_nan=False, description="[s]")]
ClassIds = Annotated[list[Id], Field(max_length=MAX_CLASSES)]


def _depth(value: Any, limit: int) -> int:
    """How deep `value` nests (lists and objects), counting no further than `limit` + 1."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict | list) and depth <= limit + 1:
            deepest = max(deepest, depth)
            children = item.values() if isinstance(item, dict) else item
            stack.extend((child, depth + 1) for child in children)
    return deepest


def _small_json(value: dict[str, Any] | None) -> dict[str, Any] | None:
    """Storable JSON: UTF-8 text (no lone surrogate), not too deep, not too long."""
    if value is None:
        return value
    if _depth(value, MAX_PARAMS_DEPTH) > MAX_PARAMS_DEPTH:
        raise ValueError(f"nests deeper than {MAX_PARAMS_DEPTH} levels")
    try:
        text = orjson.dumps(value)
    except orjson.JSONEncodeError as exc:
        raise ValueError(f"is not storable JSON ({exc}); text must be valid UTF-8") from None
    if len(text) > MAX_PARAMS_CHARS:
        raise ValueError(f"at most {MAX_PARAMS_CHARS} characters of JSON")
    return value


def _distinct(value: list[int] | None) -> list[int] | None:
    if value is not None and len(set(value)) != len(value):
        raise ValueError("ids must not repeat")
    return value


class MissionCreate(BaseModel):
    """With `template`, the shipped template fills every field the request leaves out."""

    model_config = ConfigDict(extra="forbid")
    template: TemplateSlug | None = Field(
        default=None, description="a slug of GET /api/mission-templates"
    )
    title: Title
    description: Description = ""
    yard_id: Id
    rover_id: Id | None = Field(description="None only for kind teamsim")
    kind: MissionKind
    uplink_delay_s: Delay
    downlink_delay_s: Delay
    windows: Windows | None = None
    class_ids: ClassIds
    observer_class_ids: ClassIds = Field(
        default_factory=list, description="classes of any school whose members observe"
    )
    uplink_bandwidth_bps: Bandwidth | None = None
    downlink_bandwidth_bps: Bandwidth | None = None
    message_ttl_s: Ttl | None = None
    params: dict[str, Any] = Field(
        default_factory=dict, description="kind-specific, e.g. teamsim case and seed"
    )
    objectives: Objectives = Field(
        default_factory=list, description="what the server checks of each run (docs/objectives.md)"
    )

    _params = field_validator("params")(_small_json)
    _ids = field_validator("class_ids", "observer_class_ids")(_distinct)

    @model_validator(mode="before")
    @classmethod
    def _from_template(cls, data: Any) -> Any:
        if isinstance(data, dict) and isinstance(data.get("template"), str):
            template = BY_SLUG.get(data["template"])
            if template is not None:  # an unknown slug is refused by the field's type
                return {**template.mission_fields(), **data}
        return data


class MissionUpdate(BaseModel):
    """Every field optional; only the fields sent are applied."""

    model_config = ConfigDict(extra="forbid")
    title: Title | None = None
    description: Description | None = None
    yard_id: Id | None = None
    rover_id: Id | None = None
    kind: MissionKind | None = None
    uplink_delay_s: Delay | None = None
    downlink_delay_s: Delay | None = None
    windows: Windows | None = None
    class_ids: ClassIds | None = None
    observer_class_ids: ClassIds | None = None
    uplink_bandwidth_bps: Bandwidth | None = None
    downlink_bandwidth_bps: Bandwidth | None = None
    message_ttl_s: Ttl | None = None
    params: dict[str, Any] | None = None
    objectives: Objectives | None = None

    _params = field_validator("params")(_small_json)
    _ids = field_validator("class_ids", "observer_class_ids")(_distinct)


class MissionPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    school_id: int
    created_by_id: int | None
    title: str
    description: str
    kind: MissionKind
    yard_id: int
    rover_id: int | None
    # in lists: one name for everyone (students and observers may list no rovers)
    rover_name: str | None = Field(default=None, description="the rover's name (in lists)")
    uplink_delay_s: float
    downlink_delay_s: float
    windows: Windows | None
    class_ids: list[int]
    observer_class_ids: list[int]
    uplink_bandwidth_bps: float | None
    downlink_bandwidth_bps: float | None
    message_ttl_s: float | None
    params: dict[str, Any]
    objectives: list[dict[str, Any]]
    template: str | None
    created_at: dt.datetime
    updated_at: dt.datetime


MissionList = Page[MissionPublic]
