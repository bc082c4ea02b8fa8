"""A local OpenAI-compatible chat server for tests and benchmarks (no model behind it).

    def answer(request: dict) -> str:                  # the parsed JSON body -> the reply text
        return '{"reasoning": "closest", "id": 0}'

    with OpenAITestServer(answer, delay=0.05) as server:   # 127.0.0.1, a free port, own thread
        backend = OpenAIChatBackend(server.base_url, "test-model")
        ...
    server.requests                                     # every request body received, in order

Scripted in-process backends (no server): ``ScriptedChat(name, respond)`` answers each
conversation with ``respond(text, images)`` and keeps what it saw; ``ScriptedDetector`` returns
fixed detections. Give either ``identity=`` to stand for a particular checkpoint in cache keys.

``answer`` may also return ``(status, payload_dict)`` or ``(status, payload_dict, headers)`` to
send an error or a custom body, which is how the tests script 429/500 retries (``Retry-After``)
and a server that refuses ``response_format``. ``server.headers`` keeps each request's headers.
Each request is answered after ``delay`` seconds on its own thread (keep-alive connections),
so concurrency can be measured.
"""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Callable, Sequence
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

from methods.backends.base import Reply
from methods.base import Method, Option
from methods.records import Prediction

Responder = Callable[[dict[str, Any]], Any]  # -> str | (status, payload) | (status, payload, headers)


def conversation_parts(messages: Any) -> tuple[str, list[Any]]:
    """A conversation's text parts joined by newlines, and its images in order (what a scripted backend sees)."""
    texts, images = [], []
    for message in messages:
        content = message["content"]
        parts = [{"type": "text", "text": content}] if isinstance(content, str) else content
        for part in parts:
            if part["type"] == "text":
                texts.append(part["text"])
            else:
                images.append(part["image"])
    return "\n".join(texts), images


class ScriptedChat:
    """A ChatBackend answering ``respond(text, images)``; records each conversation's text and schema."""

    def __init__(self, name: str, respond: Callable[[str, list[Any]], Any], identity: dict[str, Any] | None = None):
        self.name = name
        self.respond = respond
        self.seen: list[tuple[str, list[Any]]] = []
        self.schemas: list[dict[str, Any] | None] = []
        self._identity = identity

    def identity(self) -> dict[str, Any]:
        """The model identity cache keys hold (``{"name": name}`` unless one was given)."""
        return dict(self._identity or {"name": self.name})

    def chat(self, messages: Any, *, max_tokens: int = 512, json_schema: dict[str, Any] | None = None) -> str:
        """The scripted reply (an exception it returns is raised; a :class:`Reply` is returned as it is)."""
        text, images = conversation_parts(messages)
        self.seen.append((text, images))
        self.schemas.append(json_schema)
        answer = self.respond(text, images)
        if isinstance(answer, Exception):
            raise answer
        return answer if isinstance(answer, Reply) else str(answer)

    def chat_many(self, conversations: Any, *, max_tokens: int = 512, json_schema: dict[str, Any] | None = None):
        """One scripted reply per conversation, in order."""
        return [self.chat(c, max_tokens=max_tokens, json_schema=json_schema) for c in conversations]


class ScriptedDetector:
    """A DetectorBackend that finds a truck and a car in every image (the test data's c2 and c0)."""

    name = "fake-dino"
    box_threshold = 0.35

    def __init__(self) -> None:
        self.calls: list[list[str]] = []

    def detect(self, image: Any, labels: Any) -> list[Any]:
        """The two fixed detections, best first."""
        from methods.backends.base import Detection

        self.calls.append(list(labels))
        return [Detection((200.0, 50.0, 90.0, 70.0), "truck", 0.8), Detection((10.0, 60.0, 120.0, 90.0), "car", 0.6)]


def completion(text: str | None, model: str = "test-model", finish_reason: str = "stop") -> dict[str, Any]:
    """A minimal chat-completion response body carrying ``text`` (None: ``content: null``)."""
    return {
        "id": "chatcmpl-test",
        "object": "chat.completion",
        "model": model,
        "choices": [{"index": 0, "message": {"role": "assistant", "content": text}, "finish_reason": finish_reason}],
        "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2},
    }


def request_text(request: dict[str, Any]) -> str:
    """All text of a request's messages, joined (image parts skipped)."""
    texts = []
    for message in request.get("messages", []):
        content = message.get("content")
        if isinstance(content, str):
            texts.append(content)
        elif isinstance(content, list):
            texts.extend(part.get("text", "") for part in content if part.get("type") == "text")
    return "\n".join(texts)


class OpenAITestServer:
    """``POST /v1/chat/completions`` answered by a Python function after a fixed delay."""

    def __init__(self, responder: Responder, delay: float = 0.0, host: str = "127.0.0.1", port: int = 0) -> None:
        self.responder = responder
        self.delay = float(delay)
        self.requests: list[dict[str, Any]] = []
        self.headers: list[dict[str, str]] = []
        self._lock = threading.Lock()
        self.active = 0
        self.max_active = 0
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"
            disable_nagle_algorithm = True  # headers and body leave at once (no 40 ms delayed-ACK stall)

            def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - silence
                return

            def _send(self, status: int, payload: dict[str, Any], headers: dict[str, str] | None = None) -> None:
                data = json.dumps(payload).encode()
                self.send_response(status)
                for name, value in (headers or {}).items():
                    self.send_header(name, value)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def do_POST(self) -> None:  # noqa: N802 - http.server API
                length = int(self.headers.get("Content-Length") or 0)
                body = self.rfile.read(length)
                if not self.path.rstrip("/").endswith("/chat/completions"):
                    self._send(404, {"error": {"message": f"no route {self.path}"}})
                    return
                try:
                    request = json.loads(body)
                except ValueError:
                    self._send(400, {"error": {"message": "body is not JSON"}})
                    return
                with server._lock:
                    server.requests.append(request)
                    server.headers.append({k.lower(): v for k, v in self.headers.items()})
                    server.active += 1
                    server.max_active = max(server.max_active, server.active)
                try:
                    if server.delay:
                        time.sleep(server.delay)
                    result = server.responder(request)
                except Exception as error:  # noqa: BLE001 - a broken responder is a 500
                    result = (500, {"error": {"message": f"responder failed: {error}"}})
                finally:
                    with server._lock:
                        server.active -= 1
                if isinstance(result, tuple):
                    self._send(result[0], result[1], result[2] if len(result) > 2 else None)
                else:
                    self._send(200, completion(str(result), request.get("model", "test-model")))

        self._httpd = ThreadingHTTPServer((host, port), Handler)
        self._httpd.daemon_threads = True
        self._thread: threading.Thread | None = None

    @property
    def base_url(self) -> str:
        """``http://127.0.0.1:PORT/v1``."""
        host, port = self._httpd.server_address[:2]
        return f"http://{host!s}:{port}/v1"

    def start(self) -> OpenAITestServer:
        """Serve on a background thread."""
        self._thread = threading.Thread(target=self._httpd.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and close the socket."""
        self._httpd.shutdown()
        self._httpd.server_close()
        if self._thread is not None:
            self._thread.join()

    def __enter__(self) -> OpenAITestServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def write_test_data(
    folder: str | Path,
    n_rows: int = 6,
    images: bool = True,
    frames: int | None = None,
    expressions: list[str] | None = None,
) -> Path:
    """A small prepared split for tests: ``folder/data/val.parquet`` (+ ``folder/images/*.png``).

    Row ``i`` is on frame ``i % frames`` (default: two rows per frame) and has four candidates:
    ``c0`` a large car, ``c1`` a pedestrian, ``c2`` a truck (the target), ``c3`` a small car
    near the image centre, with scores 0.9, 0.8, 0.7, 0.6 and 3D centres. Expressions cycle
    through ``expressions`` (default: truck, car, person commands). Returns the Parquet path.
    """
    from PIL import Image, ImageDraw

    from llmrg_data.schema import provenance, rows_to_table, write_table

    folder = Path(folder)
    texts = expressions or ["park behind the truck", "follow that car", "stop near the person"]
    frames = frames or max(1, (n_rows + 1) // 2)
    width, height = 320, 180
    boxes = {
        "c0": ([10.0, 60.0, 120.0, 90.0], "vehicle.car", 0.9, [-6.0, 1.0, 12.0]),
        "c1": ([140.0, 70.0, 20.0, 50.0], "human.pedestrian.adult", 0.8, [-1.0, 1.0, 15.0]),
        "c2": ([200.0, 50.0, 90.0, 70.0], "vehicle.truck", 0.7, [5.0, 1.0, 18.0]),
        "c3": ([150.0, 80.0, 24.0, 16.0], "vehicle.car", 0.6, [0.2, 1.0, 30.0]),
    }
    if images:
        (folder / "images").mkdir(parents=True, exist_ok=True)
    rows = []
    for i in range(n_rows):
        frame = i % frames
        image_path = f"images/frame_{frame}.png"
        if images and not (folder / image_path).exists():
            image = Image.new("RGB", (width, height), ((90 + 10 * frame) % 256, (120 + frame // 16) % 256, 140))
            draw = ImageDraw.Draw(image)
            for k, (box, _, _, _) in enumerate(boxes.values()):
                x, y, w, h = box
                draw.rectangle([x, y, x + w, y + h], fill=(40 * k + 60, 30 * frame % 255, 200 - 40 * k))
            image.save(folder / image_path)
        candidates = [
            {
                "id": cid,
                "category": category,
                "box": box,
                "score": score,
                "source": "gt",
                "center_3d": center,
                "distance": sum(v * v for v in center) ** 0.5,
                "is_target": cid == "c2",
            }
            for cid, (box, category, score, center) in boxes.items()
        ]
        rows.append(
            {
                "sample_id": f"s{i:03d}",
                "dataset": "test",
                "split": "val",
                "expression": texts[i % len(texts)],
                "frame_id": f"f{frame}",
                "image_path": image_path,
                "image_width": width,
                "image_height": height,
                "target_box": list(boxes["c2"][0]),
                "target_category": "vehicle.truck",
                "target_id": "c2",
                "candidates": candidates,
            }
        )
    return write_table(rows_to_table(rows), folder / "data" / "val.parquet", provenance("test", "val", []))


class BusyMethod(Method):
    """A model-free test method that spends time per row: ``cpu_ms`` of CPU, ``sleep_ms`` of waiting.

    It answers like ``largest`` (the largest candidate), so its rows are deterministic. Not
    registered as a plugin; tests and benchmarks add it to the registry themselves::

        installed = methods.registry.available
        busy = "methods.scripted:BusyMethod"
        monkeypatch.setattr(methods.registry, "available", lambda: {**installed(), "test-busy": busy})

    With ``pid_dir`` set, each instance writes an empty file named after its process id there
    (how the tests find a Ray worker's process to kill).
    """

    name = "test-busy"
    version = "1"
    description = "Test method: the largest candidate, after cpu_ms of CPU and sleep_ms of sleep per row."
    options = {
        "cpu_ms": Option(0.0, "milliseconds of CPU spent per row", float),
        "sleep_ms": Option(0.0, "milliseconds slept per row", float),
        "pid_dir": Option(None, "folder for a file named after each instance's process id", str),
    }

    def __init__(self, context: Any) -> None:
        super().__init__(context)
        if self.opts["pid_dir"]:
            folder = Path(self.opts["pid_dir"])
            folder.mkdir(parents=True, exist_ok=True)
            (folder / str(os.getpid())).touch()

    def predict_batch(self, rows: Sequence[dict[str, Any]]) -> list[Prediction]:
        predictions = []
        for row in rows:
            end = time.thread_time() + self.opts["cpu_ms"] / 1000.0
            while time.thread_time() < end:
                pass
            if self.opts["sleep_ms"]:
                time.sleep(self.opts["sleep_ms"] / 1000.0)
            candidates = row.get("candidates") or []
            chosen = max(candidates, key=lambda c: c["box"][2] * c["box"][3]) if candidates else None
            predictions.append(self.choose(row, candidates, chosen, error="no_candidates"))
        return predictions


class FixedLatencyDetector:
    """A detector for tests and benchmarks: one device that takes ``seconds_per_image`` per image.

        ``detect_many`` holds the device for ``len(images) x seconds_per_image`` (a batch costs what
        its images cost, as on a busy GPU) and answers the same ``boxes`` (xywh, label, score) for
        every image; ``detect`` is a batch of one. ``batches`` records each call's image count and
    ``asked`` every image's phrases.
    """

    name = "fixed-latency-detector"
    thread_safe = True  # the device lock below serialises the calls
    box_threshold = 0.35

    def __init__(
        self, seconds_per_image: float = 0.04, boxes: list[tuple[list[float], str, float]] | None = None
    ) -> None:
        self.seconds_per_image = float(seconds_per_image)
        self.boxes = boxes or [
            ([200.0, 50.0, 90.0, 70.0], "truck", 0.8),
            ([10.0, 60.0, 120.0, 90.0], "car", 0.7),
            ([140.0, 70.0, 20.0, 50.0], "person", 0.6),
            ([150.0, 80.0, 24.0, 16.0], "car", 0.5),
        ]
        self.batches: list[int] = []
        self.asked: list[list[str]] = []
        self._device = threading.Lock()

    def detect_many(self, images: list[Any], label_lists: list[list[str]]) -> list[list[Any]]:
        """The same boxes for every image, after ``len(images) x seconds_per_image`` on the device."""
        from methods.backends.base import Detection

        with self._device:
            time.sleep(self.seconds_per_image * len(images))
            self.batches.append(len(images))
            self.asked.extend(list(labels) for labels in label_lists)
        return [
            [
                Detection((box[0], box[1], box[2], box[3]), label if label in labels else labels[0], score)
                for box, label, score in self.boxes
            ]
            for labels in label_lists
        ]

    def detect(self, image: Any, labels: list[str]) -> list[Any]:
        """A batch of one."""
        return self.detect_many([image], [list(labels)])[0]
