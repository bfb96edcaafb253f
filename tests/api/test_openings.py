"""Streams being opened at once are bounded (api/sessions/openings.py): a place is given back
after the first frame, or after its hold at the latest."""

from __future__ import annotations

import asyncio

from ionet.api.sessions.openings import Openings


async def turns(n: int = 5) -> None:
    for _ in range(n):
        await asyncio.sleep(0)


def test_a_newcomer_waits_for_a_place_and_gets_the_first_given_back() -> None:
    async def go() -> None:
        openings = Openings(places=2, hold_s=60.0)
        first = await openings.enter()
        await openings.enter()
        third = asyncio.create_task(openings.enter())
        await turns()
        assert not third.done()  # both places held: no timer fires within the test
        first()
        first()  # given back once only: the place is not given twice
        await asyncio.wait_for(third, 10)
        fourth = asyncio.create_task(openings.enter())
        await turns()
        assert not fourth.done()
        fourth.cancel()

    asyncio.run(go())


def test_a_place_is_given_back_after_its_hold_without_a_frame() -> None:
    async def go() -> None:
        openings = Openings(places=1, hold_s=0.01)
        await openings.enter()  # a client that connects and sends nothing
        await asyncio.wait_for(openings.enter(), 10)

    asyncio.run(go())
