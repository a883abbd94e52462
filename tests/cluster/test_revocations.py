"""A logout on one process closes the user's sockets on another and refuses the next request
there: the revocation crosses the bus (the periodic re-check is set far beyond the deadline)."""

from __future__ import annotations

import asyncio

import httpx
import pytest
import websockets

from tests.cluster.conftest import Cluster
from tests.waiting import HANDSHAKE_S


@pytest.mark.slow
async def test_a_logout_on_process_2_closes_the_socket_on_process_3(cluster: Cluster) -> None:
    world = cluster.world
    second, third = cluster.processes[1], cluster.processes[2]
    headers = world.student.headers
    async with httpx.AsyncClient(timeout=20) as http:
        # process 3 has read (and may have cached) the credential
        assert (await http.get(f"{third.http}/api/me", headers=headers)).status_code == 200
        url = third.ws(f"/ws/runs/{world.run_id}?token={world.student.token}")
        async with websockets.connect(url, compression=None, open_timeout=HANDSHAKE_S) as socket:
            await socket.send('{"op": "subscribe", "topic": "/odom"}')
            logout = await http.post(f"{second.http}/api/auth/logout", headers=headers)
            assert logout.status_code == 204, logout.text
            with pytest.raises(websockets.ConnectionClosed) as closed:
                # the re-check timer is 600 s: only the broadcast closes it within this
                async with asyncio.timeout(30):
                    while True:
                        await socket.recv()  # whatever comes before the close
            assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008
        refused = await http.get(f"{third.http}/api/me", headers=headers)
        assert refused.status_code == 401
