"""``marl-inspect EXPERIMENT | RUN_DIR``: watch and steer a team in the browser (docs/inspector.md).

    marl-inspect rescue_1-small_empty-base                  # random actions; take over any robot with a click
    marl-inspect runs/my_run --seed 1000000 --port 8765     # a trained run's policy, its Q-maps, or random actions

Serves a local web app on 127.0.0.1 only (reach it from another machine with ``ssh -L``) and prints its address.
Each browser page gets its own env, stepped on the server one decision at a time.
"""

from __future__ import annotations

import errno
import socket
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from marl_agents.errors import CheckpointError, ConfigError, InspectorError
from sim_env.cli import CommandParser, bounded_int, refuse
from sim_env.errors import SimEnvError

HOST = "127.0.0.1"
DEFAULT_PORT = 8765
INSTALL_HINT = "marl-inspect needs starlette and uvicorn: pip install 'spatial-intention-maps[inspect]'"


def bind(port: int) -> socket.socket:
    """A listening socket on 127.0.0.1:``port`` (0: any free port); a port in use is an ``InspectorError``."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        sock.bind((HOST, port))
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise InspectorError(f"port {port} on {HOST} is in use; pick another with --port (0 picks a free one)") \
                from None  # fmt: skip
        raise InspectorError(f"cannot listen on {HOST}:{port}: {exc.strerror}") from None
    sock.listen(128)
    return sock


def _server(target: str | Path, seed: int, max_sessions: int) -> Any:
    try:
        import uvicorn

        from marl_agents.inspector.app import create_app
    except ImportError as exc:
        raise InspectorError(f"{INSTALL_HINT} ({exc})") from None
    from marl_agents.inspector.sources import resolve_source

    app = create_app(resolve_source(target), seed=seed, max_sessions=max_sessions)
    return uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="on"))


@dataclass
class RunningInspector:
    """An inspector served from a background thread (``start``): open ``url``; ``stop()`` ends it."""

    url: str
    server: Any
    thread: threading.Thread

    def stop(self, timeout: float = 10.0) -> None:
        self.server.should_exit = True
        self.thread.join(timeout)

    def __enter__(self) -> RunningInspector:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def start(target: str | Path, seed: int = 0, port: int = 0, max_sessions: int = 8) -> RunningInspector:
    """Serve ``target`` (an experiment name or a run folder) in a background thread, for a notebook or a test.

    ``port=0`` picks a free port; the address is ``.url``. In a notebook:
    ``IPython.display.IFrame(start("rescue_1-small_empty-base").url, width=1300, height=900)``.
    """
    server = _server(target, seed, max_sessions)
    sock = bind(port)
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True, name="marl-inspect")
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise InspectorError("the inspector's server did not start")
        time.sleep(0.02)
    return RunningInspector(f"http://{HOST}:{sock.getsockname()[1]}/", server, thread)


def main(argv: list[str] | None = None) -> int:
    parser = CommandParser(prog="marl-inspect", description=__doc__.split("\n\n")[0])
    parser.add_argument("target", help="a paper experiment name (e.g. rescue_1-small_empty-base) or a run folder "
                                       "written by marl-train")  # fmt: skip
    parser.add_argument("--seed", type=bounded_int(0), default=0, help="the first episode's env seed (default 0; "
                        "marl-eval's test episodes are 1000000 + i)")  # fmt: skip
    parser.add_argument("--port", type=bounded_int(0, 65535), default=DEFAULT_PORT,
                        help=f"port on {HOST} (default {DEFAULT_PORT}; 0 picks a free one)")  # fmt: skip
    parser.add_argument("--max-sessions", type=bounded_int(1), default=8,
                        help="browser pages served at once, one env each (default 8)")  # fmt: skip
    args = parser.parse_args(argv)
    try:
        server = _server(args.target, args.seed, args.max_sessions)
        sock = bind(args.port)
    except (InspectorError, ConfigError, CheckpointError, SimEnvError) as exc:
        return refuse(parser.prog, exc)
    print(f"marl-inspect: {args.target} at http://{HOST}:{sock.getsockname()[1]}/ (Ctrl-C stops it)", flush=True)
    server.run(sockets=[sock])
    return 0


if __name__ == "__main__":
    sys.exit(main())
