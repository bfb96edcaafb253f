"""REST request and response bodies; they also document the API in OpenAPI."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

from ionet.api.wire.protocol import Initial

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


class SegmentOut(BaseModel):
    t0: float
    t1: float
    attachment: str


class TrajectoryResponse(BaseModel):
    poses: list[PoseOut]
    segments: list[SegmentOut] = Field(description="runs of poses made with one attachment")
    model: dict[str, Any] = Field(description="manifest version, precision, models used")
    counters: dict[str, int] = Field(description="samples used and dropped, windows, switches")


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
