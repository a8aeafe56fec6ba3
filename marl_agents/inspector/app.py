"""The web app: one page, and a small JSON API over ``InspectorSession``s (one per browser page).

Every handler that touches an env runs in a worker thread (``run_in_threadpool``) behind that session's lock, so a
long step never blocks the event loop: other pages, and this page's pictures, are served meanwhile. Refused input
answers 400 (404 for an unknown session) with ``{"error": "<one line>"}``, which the page shows as it is.
"""

from __future__ import annotations

import contextlib
import itertools
import secrets
import threading
from collections import OrderedDict
from collections.abc import AsyncIterator, Callable
from importlib import resources
from typing import Any

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import HTMLResponse, JSONResponse, Response
from starlette.routing import Route

from marl_agents.errors import MarlAgentsError
from marl_agents.inspector.session import InspectorSession
from marl_agents.inspector.sources import Source
from sim_env.errors import SimEnvError

REFUSED = (MarlAgentsError, SimEnvError)


class UnknownSessionError(KeyError):
    """No live session has this id (closed, evicted, or from before a restart)."""


class SessionStore:
    """At most ``max_sessions`` live sessions; opening one more closes the least recently used."""

    def __init__(self, source: Source, seed: int, max_sessions: int):
        self.source, self.seed, self.max_sessions = source, seed, max_sessions
        self._sessions: OrderedDict[str, InspectorSession] = OrderedDict()
        self._lock = threading.Lock()
        self._ids = itertools.count(1)

    def open(self) -> tuple[str, InspectorSession]:
        session = InspectorSession(self.source, self.seed)  # built outside the store's lock: it takes seconds
        sid = f"{next(self._ids)}-{secrets.token_hex(4)}"
        with self._lock:
            self._sessions[sid] = session
            evicted = []
            while len(self._sessions) > self.max_sessions:
                evicted.append(self._sessions.popitem(last=False)[1])
        for old in evicted:
            with old.lock:
                old.close()
        return sid, session

    def get(self, sid: str) -> InspectorSession:
        with self._lock:
            if sid not in self._sessions:
                raise UnknownSessionError(sid)
            self._sessions.move_to_end(sid)
            return self._sessions[sid]

    def close(self, sid: str) -> None:
        with self._lock:
            session = self._sessions.pop(sid, None)
        if session is not None:
            with session.lock:
                session.close()

    def close_all(self) -> None:
        for sid in list(self._sessions):
            self.close(sid)

    def __len__(self) -> int:
        return len(self._sessions)


def _page() -> str:
    return resources.files("marl_agents.inspector").joinpath("page.html").read_text(encoding="utf-8")


def create_app(source: Source, seed: int = 0, max_sessions: int = 8) -> Starlette:
    """The Starlette app serving ``source``; ``app.state.sessions`` is its ``SessionStore``."""
    store = SessionStore(source, seed, max_sessions)
    closed_message = (f"this inspector session is closed (the server restarted, or more than --max-sessions "
                      f"{max_sessions} pages were opened since); reload the page")  # fmt: skip
    page = _page()

    def error(message: str, status: int = 400) -> JSONResponse:
        return JSONResponse({"error": " ".join(message.split())}, status_code=status)

    async def body(request: Request) -> dict[str, Any]:
        if not (await request.body()).strip():
            return {}
        try:
            data = await request.json()
        except ValueError:
            raise MarlAgentsError("the request body is not JSON") from None
        if not isinstance(data, dict):
            raise MarlAgentsError("the request body must be a JSON object")
        return data

    async def in_session(request: Request, action: Callable[[InspectorSession, dict], Any]) -> Response:
        """Run ``action(session, body)`` in a worker thread under the session's lock; answer its result or the
        session's state."""
        try:
            session = store.get(request.path_params["sid"])
        except UnknownSessionError:
            return error(closed_message, 404)
        try:
            data = await body(request)
        except REFUSED as exc:
            return error(str(exc))

        def locked() -> Any:
            with session.lock:
                if session.closed:  # closed (past --max-sessions) while this request waited for it
                    return error(closed_message, 404)
                result = action(session, data)
                return session.state() if result is None else result

        try:
            result = await run_in_threadpool(locked)
        except REFUSED as exc:
            return error(str(exc))
        return result if isinstance(result, Response) else JSONResponse(result)

    def unknown_keys(data: dict, allowed: tuple[str, ...]) -> None:
        extra = sorted(set(data) - set(allowed))
        if extra:
            raise MarlAgentsError(f"unknown field(s) {', '.join(map(repr, extra))}; valid: {', '.join(allowed)}")

    async def index(request: Request) -> Response:
        return HTMLResponse(page)

    async def health(request: Request) -> Response:
        return JSONResponse({"ok": True, "source": source.label, "sessions": len(store)})

    async def open_session(request: Request) -> Response:
        try:
            sid, session = await run_in_threadpool(store.open)
        except REFUSED as exc:
            return error(str(exc))

        def first_state() -> dict[str, Any]:
            with session.lock:
                return session.state()

        state = await run_in_threadpool(first_state)
        return JSONResponse({"session": sid, "state": state})

    async def close_session(request: Request) -> Response:
        await run_in_threadpool(store.close, request.path_params["sid"])
        return JSONResponse({"closed": request.path_params["sid"]})

    async def state(request: Request) -> Response:
        return await in_session(request, lambda s, d: None)

    async def step(request: Request) -> Response:
        return await in_session(request, lambda s, d: s.step())

    def _reset(s: InspectorSession, d: dict) -> None:
        unknown_keys(d, ("seed",))
        s.reset(d.get("seed", s.seed))

    async def reset(request: Request) -> Response:
        return await in_session(request, _reset)

    def _click(s: InspectorSession, d: dict) -> None:
        unknown_keys(d, ("agent", "channel", "row", "col"))
        missing = [k for k in ("agent", "row", "col") if k not in d]
        if missing:
            raise MarlAgentsError(f"a click needs {', '.join(missing)}")
        s.click(d["agent"], d.get("channel", 0), d["row"], d["col"])

    async def click(request: Request) -> Response:
        return await in_session(request, _click)

    def _configure(s: InspectorSession, d: dict) -> None:
        unknown_keys(d, ("follow", "policy", "epsilon", "manual"))
        if "manual" in d and not isinstance(d["manual"], dict):
            raise MarlAgentsError("manual must map agent names to true (yours) or false (the policy's)")
        s.configure(follow=d.get("follow", ...), policy=d.get("policy"), epsilon=d.get("epsilon"),
                    manual=d.get("manual"))  # fmt: skip

    async def configure(request: Request) -> Response:
        return await in_session(request, _configure)

    async def picture(request: Request) -> Response:
        name = request.path_params["name"]
        return await in_session(request, lambda s, d: Response(s.picture(name), media_type="image/png",
                                                               headers={"Cache-Control": "no-store"}))  # fmt: skip

    async def frame(request: Request) -> Response:
        def png(s: InspectorSession, d: dict) -> Response:
            name = f"inspect-seed{s.seed}-decision{s.decisions}.png"
            return Response(s.picture("frame"), media_type="image/png",
                            headers={"Content-Disposition": f'attachment; filename="{name}"'})  # fmt: skip

        return await in_session(request, png)

    async def episode(request: Request) -> Response:
        def gif(s: InspectorSession, d: dict) -> Response:
            name = f"inspect-seed{s.seed}-{s.decisions}-decisions.gif"
            return Response(s.episode_gif(), media_type="image/gif",
                            headers={"Content-Disposition": f'attachment; filename="{name}"'})  # fmt: skip

        return await in_session(request, gif)

    base = "/api/sessions/{sid}"
    routes = [
        Route("/", index),
        Route("/api/health", health),
        Route("/api/sessions", open_session, methods=["POST"]),
        Route(base, close_session, methods=["DELETE", "POST"]),  # POST: navigator.sendBeacon when a page closes
        Route(base + "/state", state),
        Route(base + "/step", step, methods=["POST"]),
        Route(base + "/reset", reset, methods=["POST"]),
        Route(base + "/click", click, methods=["POST"]),
        Route(base + "/settings", configure, methods=["POST"]),
        Route(base + "/picture/{name}.png", picture),
        Route(base + "/frame.png", frame),
        Route(base + "/episode.gif", episode),
    ]

    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        yield
        store.close_all()

    app = Starlette(routes=routes, lifespan=lifespan)
    app.state.sessions = store
    return app
