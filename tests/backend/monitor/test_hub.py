"""The live hub: every client gets every message, a stalled one loses its oldest only."""

from __future__ import annotations

import asyncio
import json
import threading

from backend.monitor.hub import Hub


def test_a_stalled_client_loses_its_oldest_messages_and_the_others_lose_none() -> None:
    async def scenario() -> tuple[list[int], list[int], int, int]:
        hub = Hub(client_queue=8)
        hub.bind(asyncio.get_running_loop())
        hub.publish({"n": -1})  # nobody listens yet: dropped at once
        async with hub.subscribe() as fast, hub.subscribe() as stalled:
            assert hub.clients == 2
            got: list[int] = []
            read_one = threading.Semaphore(0)

            async def read() -> None:
                while len(got) < 100:
                    got.append(json.loads(await fast.get())["n"])
                    read_one.release()

            def publish() -> None:  # from another thread, as the serial reader does
                for i in range(100):
                    hub.publish({"n": i})
                    assert read_one.acquire(timeout=30)  # the fast client keeps up

            reader = asyncio.create_task(read())
            thread = threading.Thread(target=publish)
            thread.start()
            await asyncio.to_thread(thread.join)
            await asyncio.wait_for(reader, timeout=30)
            kept = [json.loads(await stalled.get())["n"] for _ in range(8)]
            dropped = stalled.dropped
        return got, kept, dropped, hub.clients

    got, kept, dropped, left = asyncio.run(scenario())
    assert got == list(range(100))
    assert kept == list(range(92, 100)) and dropped == 92
    assert left == 0


def test_publish_before_the_loop_is_bound_or_after_it_closed_is_harmless() -> None:
    hub = Hub()
    hub.publish({"n": 1})
    loop = asyncio.new_event_loop()
    hub.bind(loop)

    async def subscribe_and_close() -> None:
        async with hub.subscribe():
            pass

    loop.run_until_complete(subscribe_and_close())
    loop.close()
    hub.publish({"n": 2})  # no client, closed loop: nothing happens
