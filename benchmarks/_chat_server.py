"""The benchmarks' fake OpenAI-compatible chat server: asyncio, keep-alive, in its own process.

    with chat_server(0.05, '{"reasoning": "benchmark", "id": 0}') as base_url:   # http://127.0.0.1:PORT/v1
        ...

Every request is answered after exactly ``delay`` seconds: with the reply of the first
``(marker, reply)`` in ``answers`` whose marker occurs in the request body, else ``default``.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Iterator, Sequence
from contextlib import contextmanager


def serve(
    port_queue: multiprocessing.Queue, delay: float, default: str, answers: Sequence[tuple[str, str]] = ()
) -> None:  # type: ignore[type-arg]
    """Serve on a free 127.0.0.1 port (its base URL is put on ``port_queue``) until terminated."""
    import asyncio
    import json

    from methods.scripted import completion

    def response(text: str) -> bytes:
        body = json.dumps(completion(text)).encode()
        return b"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: %d\r\n\r\n%s" % (len(body), body)

    replies = [(marker.encode(), response(reply)) for marker, reply in answers]
    fallback = response(default)

    async def handle(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            while True:
                head = await reader.readuntil(b"\r\n\r\n")
                length = 0
                for line in head.split(b"\r\n"):
                    if line.lower().startswith(b"content-length:"):
                        length = int(line.split(b":", 1)[1])
                body = await reader.readexactly(length)
                await asyncio.sleep(delay)
                writer.write(next((reply for marker, reply in replies if marker in body), fallback))
                await writer.drain()
        except (asyncio.IncompleteReadError, ConnectionError):
            writer.close()

    async def main() -> None:
        server = await asyncio.start_server(handle, "127.0.0.1", 0)
        port_queue.put(f"http://127.0.0.1:{server.sockets[0].getsockname()[1]}/v1")
        async with server:
            await server.serve_forever()

    asyncio.run(main())


@contextmanager
def chat_server(delay: float, default: str, answers: Sequence[tuple[str, str]] = ()) -> Iterator[str]:
    """:func:`serve` in a spawned process for the ``with`` block; yields its base URL."""
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    server = context.Process(target=serve, args=(queue, delay, default, answers), daemon=True)
    server.start()
    base_url = queue.get(timeout=30)
    try:
        yield base_url
    finally:
        server.terminate()
        server.join()
