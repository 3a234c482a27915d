"""`mapf view`'s web app (Starlette): the page, its static files, a JSON state, a WebSocket."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket, WebSocketDisconnect

from mapf.view.files import RunDirSource
from mapf.view.live import LiveSource
from mapf.view.state import ViewState

log = logging.getLogger("mapf.view")
STATIC = Path(__file__).parent / "static"
POLL_S = 0.1  # sources drained this often: frames come at MAPF_FRAME_HZ (4 by default)
PUSH_S = 0.25  # services and curve points go to each page this often; frames as they come
FILES_EVERY_S = 1.0
MEDIA_EVERY_S = 5.0


class Hub:
    """Owns the state and its sources; counts open pages (frames are subscribed only then)."""

    def __init__(self, state: ViewState, live: LiveSource | None, files: RunDirSource | None):
        self.state, self.live, self.files = state, live, files
        self.pages = 0
        self._files_at = self._media_at = 0.0

    def opened(self) -> None:
        self.pages += 1
        if self.live is not None:
            self.live.watch(True)

    def closed(self) -> None:
        self.pages -= 1
        if self.pages == 0 and self.live is not None:
            self.live.watch(False)

    def poll(self) -> None:
        now = time.monotonic()
        if self.live is not None:
            self.live.poll()
        if self.files is not None and now >= self._files_at:
            self._files_at = now + FILES_EVERY_S
            self.files._metrics()
            if now >= self._media_at:
                self._media_at = now + MEDIA_EVERY_S
                self.state.media = self.files.media()

    async def run(self) -> None:
        while True:
            try:
                self.poll()
            except Exception:  # a bad poll must not end the page's updates
                log.exception("poll")
            await asyncio.sleep(POLL_S)

    def snapshot(self) -> dict[str, Any]:
        s = self.state
        return {**s.update(0, 0), "frames": s.frames, "pages": self.pages,
                "viewer": self.live.counters() if self.live is not None else None}


def create_app(hub: Hub) -> Starlette:
    """The app; its lifespan runs the hub's poll loop."""

    async def index(request: Request) -> Response:
        return FileResponse(STATIC / "index.html")

    async def api_state(request: Request) -> Response:
        return JSONResponse(hub.snapshot())

    async def run_file(request: Request) -> Response:
        p = hub.files.file(request.path_params["path"]) if hub.files is not None else None
        return FileResponse(p) if p is not None else Response("not found", status_code=404)

    async def ws(websocket: WebSocket) -> None:
        await websocket.accept()
        hub.opened()
        try:
            await _serve_page(websocket, hub.state)
        except WebSocketDisconnect:
            pass
        finally:
            hub.closed()

    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        hub.poll()
        task = asyncio.create_task(hub.run())
        try:
            yield
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    return Starlette(routes=[
        Route("/", index), Route("/api/state", api_state),
        Route("/files/{path:path}", run_file), WebSocketRoute("/ws", ws),
        Mount("/static", StaticFiles(directory=STATIC), name="static"),
    ], lifespan=lifespan)


async def _serve_page(websocket: WebSocket, state: ViewState) -> None:
    """Push updates (services, new points) every PUSH_S and each new frame; stop on close."""
    points = zero_shot = 0
    frame_seq = -1
    next_push = 0.0
    while True:
        now = time.monotonic()
        if state.frame_seq != frame_seq and state.frames:
            frame_seq = state.frame_seq
            await websocket.send_json({"type": "frames", "frames": state.frames})
        if now >= next_push:
            next_push = now + PUSH_S
            msg = state.update(points, zero_shot)
            points = msg["points_from"] + len(msg["points"])
            zero_shot += len(msg["zero_shot"])
            await websocket.send_json(msg)
        try:  # the page sends nothing; this notices a close within POLL_S
            got = await asyncio.wait_for(websocket.receive(), timeout=POLL_S)
        except TimeoutError:
            continue
        if got["type"] == "websocket.disconnect":
            return
