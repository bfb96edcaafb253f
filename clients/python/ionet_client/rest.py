"""`POST /v1/trajectory` and the service's other HTTP endpoints, sync and async, over httpx.

Connection failures and `503 not_ready` are retried per a `Backoff` (a trajectory request has
no side effects, so repeating it is safe).
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Mapping, Sequence
from types import TracebackType
from typing import Any
from urllib.parse import quote

import httpx

from ionet_client.backoff import Backoff
from ionet_client.errors import ServiceUnavailable, TrajectoryError
from ionet_client.messages import DevicePoses, Trajectory, with_moving
from ionet_client.stream import Initial
from ionet_client.wire import Rows, rows_of

DEFAULT_BACKOFF = Backoff(attempts=3)
PAGE = 1000  # device poses per request (the server serves at most 2,000)


def _body(
    samples: Rows, attachment: str, initial: Initial, fixes: Sequence[Mapping[str, Any]]
) -> dict[str, Any]:
    x, y, psi = initial
    body = {
        "samples": rows_of(samples),
        "attachment": attachment,
        "initial": {"x": x, "y": y, "psi": psi},
    }
    return body | {"fixes": [dict(f) for f in fixes]} if fixes else body


def _since(since: float | None) -> dict[str, float]:
    return {} if since is None else {"since": since}


def _page(since: float | None, page: int) -> dict[str, float]:
    return {**_since(since), "limit": page}


def _joined(answer: DevicePoses, more: DevicePoses) -> DevicePoses:
    """Two pages of device poses as one; a page of another session (the device started one
    meanwhile) ends the answer instead."""
    if more["session"] != answer["session"]:
        return {**answer, "next": None}
    return {**more, "poses": answer["poses"] + more["poses"]}


def _headers(token: str | None) -> dict[str, str]:
    return {} if token is None else {"Authorization": f"Bearer {token}"}


def _retry(response: httpx.Response) -> bool:
    return response.status_code == 503


def _poses(answer: Any) -> Any:
    """A trajectory or device-poses answer, its poses given `moving` where an older server
    left it out."""
    for pose in answer["poses"]:
        with_moving(pose)
    return answer


def _answer(response: httpx.Response) -> Any:
    if response.is_success:
        return response.json()
    try:
        detail = response.json()
    except ValueError:
        detail = {}
    raise TrajectoryError(
        response.status_code, detail.get("code", ""), detail.get("message", response.text)
    )


class RestClient:
    """Blocking REST client of one service, e.g. `RestClient("http://127.0.0.1:8000")`;
    `token` (from `ionet token`, with the `rest` scope) is sent as `Authorization: Bearer`."""

    def __init__(
        self,
        base_url: str,
        timeout: float = 300.0,
        backoff: Backoff = DEFAULT_BACKOFF,
        token: str | None = None,
    ) -> None:
        self._http = httpx.Client(
            base_url=base_url.rstrip("/"), timeout=timeout, headers=_headers(token)
        )
        self._backoff = backoff

    def trajectory(
        self,
        samples: Rows,
        attachment: str = "auto",
        initial: Initial = (0.0, 0.0, 0.0),
        fixes: Sequence[Mapping[str, Any]] = (),
    ) -> Trajectory:
        """Poses, segments, model and counters for rows [t, ax, ay, az, gx, gy, gz]; `fixes`
        as docs/protocol.md "Fixes" gives them ({"t", "x", "y", "sigma_m"} or lat, lon)."""
        body = _body(samples, attachment, initial, fixes)
        result: Trajectory = _poses(_answer(self._request("POST", "/v1/trajectory", json=body)))
        return result

    def device_poses(
        self, device_id: str, since: float | None = None, page: int = PAGE
    ) -> DevicePoses:
        """A device's current session's poses (after `since`, a pose time [s]), whichever
        way it streams (`GET /v1/devices/{device_id}/poses`; scope `watch` or `rest`), all
        of them, fetched `page` at a time (the server's pages hold at most 2,000)."""
        path = f"/v1/devices/{quote(device_id, safe='')}/poses"
        answer: DevicePoses = _poses(_answer(self._request("GET", path, params=_page(since, page))))
        while answer.get("next") is not None:
            params = _page(answer["next"], page)
            answer = _joined(answer, _poses(_answer(self._request("GET", path, params=params))))
        return answer

    def models(self) -> dict[str, Any]:
        """The model manifest (`GET /v1/models`)."""
        result: dict[str, Any] = _answer(self._request("GET", "/v1/models"))
        return result

    def ready(self) -> bool:
        """Whether the service has loaded and warmed its models (`GET /readyz`)."""
        try:
            return self._http.get("/readyz").status_code == 200
        except httpx.TransportError:
            return False

    def _request(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        delays = self._backoff.delays()
        while True:
            try:
                response = self._http.request(method, path, **kwargs)
                if not _retry(response):
                    return response
                why = f"{response.status_code}: {response.text}"
            except httpx.TransportError as err:
                why = f"cannot reach {self._http.base_url}: {err}"
            delay = next(delays, None)
            if delay is None:
                raise ServiceUnavailable(why)
            time.sleep(delay)

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> RestClient:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


class AsyncRestClient:
    """The asyncio twin of `RestClient`."""

    def __init__(
        self,
        base_url: str,
        timeout: float = 300.0,
        backoff: Backoff = DEFAULT_BACKOFF,
        token: str | None = None,
    ) -> None:
        self._http = httpx.AsyncClient(
            base_url=base_url.rstrip("/"), timeout=timeout, headers=_headers(token)
        )
        self._backoff = backoff

    async def trajectory(
        self,
        samples: Rows,
        attachment: str = "auto",
        initial: Initial = (0.0, 0.0, 0.0),
        fixes: Sequence[Mapping[str, Any]] = (),
    ) -> Trajectory:
        body = _body(samples, attachment, initial, fixes)
        result: Trajectory = _poses(
            _answer(await self._request("POST", "/v1/trajectory", json=body))
        )
        return result

    async def device_poses(
        self, device_id: str, since: float | None = None, page: int = PAGE
    ) -> DevicePoses:
        path = f"/v1/devices/{quote(device_id, safe='')}/poses"
        params = _page(since, page)
        answer: DevicePoses = _poses(_answer(await self._request("GET", path, params=params)))
        while answer.get("next") is not None:
            params = _page(answer["next"], page)
            more = _poses(_answer(await self._request("GET", path, params=params)))
            answer = _joined(answer, more)
        return answer

    async def models(self) -> dict[str, Any]:
        result: dict[str, Any] = _answer(await self._request("GET", "/v1/models"))
        return result

    async def ready(self) -> bool:
        try:
            return (await self._http.get("/readyz")).status_code == 200
        except httpx.TransportError:
            return False

    async def _request(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        delays = self._backoff.delays()
        while True:
            try:
                response = await self._http.request(method, path, **kwargs)
                if not _retry(response):
                    return response
                why = f"{response.status_code}: {response.text}"
            except httpx.TransportError as err:
                why = f"cannot reach {self._http.base_url}: {err}"
            delay = next(delays, None)
            if delay is None:
                raise ServiceUnavailable(why)
            await asyncio.sleep(delay)

    async def close(self) -> None:
        await self._http.aclose()

    async def __aenter__(self) -> AsyncRestClient:
        return self

    async def __aexit__(
        self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self.close()


def trajectory(
    base_url: str,
    samples: Rows,
    attachment: str = "auto",
    initial: Initial = (0.0, 0.0, 0.0),
    timeout: float = 300.0,
    token: str | None = None,
    fixes: Sequence[Mapping[str, Any]] = (),
) -> Trajectory:
    """One `POST /v1/trajectory` with a client of its own."""
    with RestClient(base_url, timeout, token=token) as client:
        return client.trajectory(samples, attachment, initial, fixes)
