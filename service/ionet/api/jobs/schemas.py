"""REST request and response bodies; they also document the API in OpenAPI."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

from ionet.api.wire.protocol import FixIn, Initial

Row = Annotated[list[float], Field(min_length=7, max_length=7)]


class TrajectoryRequest(BaseModel):
    model_config = ConfigDict(strict=True)

    samples: list[Row] = Field(
        min_length=1,
        description="rows [t, ax, ay, az, gx, gy, gz]: s, m/s^2, rad/s; |t| <= 1e10, "
        "|a| <= 1e3, |g| <= 1e2 (else bad_samples)",
    )
    attachment: str = Field("auto", description='"auto" or an attachment from GET /v1/models')
    initial: Initial = Field(default_factory=Initial)
    fixes: list[FixIn] = Field(
        default_factory=list,
        max_length=100_000,
        description="position fixes, all metric (x, y in the app's world frame) or all "
        "geodetic (lat, lon: the world frame is east, north of the first): with any, every pose "
        "is in that frame (docs/protocol.md, Fixes)",
    )
    smooth: bool = Field(
        False,
        description="use every fix in both directions: the whole track fitted onto the fixes, "
        "filtered forward, then smoothed back (RTS); every pose in the world frame where two "
        "or more fixes give its heading (docs/uncertainty.md)",
    )


class PoseOut(BaseModel):
    t: float = Field(description="device time of the stride's last sample [s]")
    x: float
    y: float
    psi: float
    attachment: str
    moving: bool = Field(
        description="false while the motion detector holds the phone still: the position does "
        "not move and the attachment keeps its value from before the stop",
    )
    cov: list[float] = Field(
        description="[cxx, cxy, cyy]: the position's covariance [m^2] (core.filter)"
    )
    sigma_heading: float = Field(description="the heading's 1-sigma [rad]; pi: not yet known")
    frame: str = Field(description='"local" before the first fix, "world" from it on')


class AnchorOut(BaseModel):
    lat: float = Field(description="degrees north (WGS84)")
    lon: float = Field(description="degrees east (WGS84)")


class SegmentOut(BaseModel):
    t0: float
    t1: float
    attachment: str


class TrajectoryResponse(BaseModel):
    poses: list[PoseOut]
    segments: list[SegmentOut] = Field(description="runs of poses made with one attachment")
    model: dict[str, Any] = Field(description="manifest version, precision, models used")
    counters: dict[str, int] = Field(description="samples used and dropped, windows, switches")
    fixes_used: int = Field(description="fixes the filter applied")
    fixes_rejected: int = Field(description="fixes beyond the filter's gate: outliers, not applied")
    anchor: AnchorOut | None = Field(
        description="with geodetic fixes, the first one's position: the world frame's origin "
        "(x east, y north of it, in metres); null without",
    )


def inline_refs(schema: dict[str, Any]) -> dict[str, Any]:
    """`schema` with its `$defs` substituted in place: an OpenAPI requestBody cannot hold
    references local to a JSON Schema document."""
    defs = schema.pop("$defs", {})

    def walk(node: Any) -> Any:
        if isinstance(node, dict):
            ref = node.get("$ref", "")
            if ref.startswith("#/$defs/"):
                return walk(defs[ref.removeprefix("#/$defs/")])
            return {k: walk(v) for k, v in node.items()}
        if isinstance(node, list):
            return [walk(v) for v in node]
        return node

    return walk(schema)
