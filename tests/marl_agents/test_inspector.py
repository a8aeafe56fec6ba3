"""``marl-inspect``'s server without a browser: its handlers (Starlette's TestClient), its pictures (the package's own
renderers), a trained run's Q-maps and greedy pixel, independent sessions, a free event loop, the command's refusals."""

from __future__ import annotations

import io
import json
import socket
import threading
import time
import urllib.request
import warnings

import cv2
import imageio.v2 as imageio
import numpy as np
import pytest

pytest.importorskip("starlette", reason="marl-inspect needs the [inspect] extra (starlette, uvicorn)")
pytest.importorskip("httpx", reason="Starlette's TestClient needs httpx")

with warnings.catch_warnings():  # Starlette 1.x suggests httpx2 for its TestClient; httpx is what it still runs on
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient

import sim_env
from marl_agents.inspector import server
from marl_agents.inspector.app import create_app
from marl_agents.inspector.session import InspectorSession
from marl_agents.inspector.sources import resolve_source
from sim_env.rendering import observation_image

TEAM = "lifting_4-small_empty-ours"  # several robots: a robot given an action stays busy while the next decides
SEED = 3


def decode(data: bytes) -> np.ndarray:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)[..., ::-1]


@pytest.fixture(scope="module")
def team_client():
    with TestClient(create_app(resolve_source(TEAM), seed=SEED, max_sessions=3)) as client:
        yield client


def open_session(client: TestClient) -> tuple[str, dict]:
    response = client.post("/api/sessions")
    assert response.status_code == 200, response.text
    return response.json()["session"], response.json()["state"]


def refused(response, status: int = 400) -> str:
    assert response.status_code == status, response.text
    message = response.json()["error"]
    assert "\n" not in message and "Traceback" not in message
    return message


def test_the_page_is_served(team_client):
    page = team_client.get("/")
    assert page.status_code == 200 and "marl-inspect" in page.text and 'id="action-map"' in page.text
    assert team_client.get("/api/health").json()["source"] == TEAM


def test_a_click_is_the_ready_agent_s_action_and_its_broadcast_ends_at_that_pixel(team_client):
    sid, state = open_session(team_client)
    assert state["decisions"] == 0 and state["seed"] == SEED and state["policies"] == ["random"]
    assert state["channel_names"] == list(sim_env.parallel_env(TEAM).channel_names())
    agent = state["ready"]
    row, col = 20, 48  # 27.5 px ahead of the robot, 0.5 px to its right
    after = team_client.post(f"/api/sessions/{sid}/click", json={"agent": agent, "channel": 0, "row": row,
                                                                   "col": col}).json()  # fmt: skip
    me = next(a for a in after["agents"] if a["name"] == agent)
    assert after["decisions"] == 1 and after["ready"] != agent
    assert me["last_action"] == {"channel": 0, "row": row, "col": col, "by": "you", "decision": 1}
    assert me["yours"] and not me["ready"]
    # A move's selected point is the clicked pixel: its distance from the robot is the pixel's from the map centre.
    reach = np.hypot(*(np.asarray(me["target"]) - me["start"]))
    assert reach == pytest.approx(np.hypot(col + 0.5 - 48, 48 - row - 0.5) / 96, abs=1e-5)
    # The others keep following the policy; a busy agent cannot be given an action; yours is not the policy's.
    others = team_client.post(f"/api/sessions/{sid}/step").json()
    assert others["decisions"] == 2 and next(a for a in others["agents"] if a["name"] == agent)["yours"]
    assert "busy" in refused(team_client.post(f"/api/sessions/{sid}/click", json={"agent": agent, "row": 1, "col": 1}))
    ready = others["ready"]
    team_client.post(f"/api/sessions/{sid}/settings", json={"manual": {ready: True}})
    assert "under your control" in refused(team_client.post(f"/api/sessions/{sid}/step"))
    handed_back = team_client.post(f"/api/sessions/{sid}/settings", json={"manual": {ready: False}}).json()
    assert not handed_back["waiting_for_you"] and team_client.post(f"/api/sessions/{sid}/step").status_code == 200


def test_bad_input_gets_a_one_line_message(team_client):
    sid, state = open_session(team_client)
    agent = state["ready"]
    post = lambda path, **kw: team_client.post(f"/api/sessions/{sid}/{path}", **kw)  # noqa: E731
    assert "outside" in refused(post("click", json={"agent": agent, "row": 96, "col": 3}))
    assert "outside" in refused(post("click", json={"agent": agent, "row": 5, "col": -1}))
    assert "no action channel 2" in refused(post("click", json={"agent": agent, "channel": 2, "row": 5, "col": 5}))
    assert "unknown agent 'robot_9'" in refused(post("click", json={"agent": "robot_9", "row": 5, "col": 5}))
    assert "must be an integer" in refused(post("click", json={"agent": agent, "row": "top", "col": 5}))
    assert "needs row" in refused(post("click", json={"agent": agent, "col": 5}))
    assert "epsilon must be a number in [0, 1]" in refused(post("settings", json={"epsilon": 2}))
    assert "epsilon must be a number" in refused(post("settings", json={"epsilon": "abc"}))
    assert "unknown policy 'trained'" in refused(post("settings", json={"policy": "trained"}))
    assert "non-negative" in refused(post("reset", json={"seed": -1}))
    assert "unknown field(s) 'speed'" in refused(post("reset", json={"speed": 1}))
    assert "not JSON" in refused(post("reset", content=b"{seed"))
    assert "no picture 'q0'" in refused(team_client.get(f"/api/sessions/{sid}/picture/q0.png"))
    assert "reload the page" in refused(team_client.get("/api/sessions/nope/state"), 404)
    assert team_client.get(f"/api/sessions/{sid}/state").json()["decisions"] == 0  # nothing was applied


def test_pictures_come_from_the_package_s_renderers_and_download(team_client):
    sid, _ = open_session(team_client)
    env = sim_env.parallel_env(TEAM, render_mode="rgb_array")
    observations, _ = env.reset(seed=SEED)
    try:
        scene = decode(team_client.get(f"/api/sessions/{sid}/picture/scene.png").content)
        np.testing.assert_array_equal(scene, env.render())
        picture = decode(team_client.get(f"/api/sessions/{sid}/picture/observation.png").content)
        first = env.agents[0]  # the first ready agent, followed by default
        np.testing.assert_array_equal(picture, observation_image(observations[first], env.channel_names()))
    finally:
        env.close()
    assert decode(team_client.get(f"/api/sessions/{sid}/picture/action_map.png").content).shape == (384, 384, 3)
    for _ in range(2):
        team_client.post(f"/api/sessions/{sid}/step")
    frame = team_client.get(f"/api/sessions/{sid}/frame.png")
    assert "attachment" in frame.headers["content-disposition"]
    assert decode(frame.content).shape[0] == scene.shape[0]
    gif = team_client.get(f"/api/sessions/{sid}/episode.gif")
    assert gif.headers["content-type"] == "image/gif"
    assert len(imageio.mimread(io.BytesIO(gif.content), format="GIF")) == 3  # the reset and two decisions


def test_sessions_are_independent_and_the_oldest_is_closed_past_the_limit(team_client):
    first, _ = open_session(team_client)
    second, _ = open_session(team_client)
    team_client.post(f"/api/sessions/{first}/step")
    assert team_client.get(f"/api/sessions/{first}/state").json()["decisions"] == 1
    assert team_client.get(f"/api/sessions/{second}/state").json()["decisions"] == 0
    store = team_client.app.state.sessions
    for _ in range(store.max_sessions):
        open_session(team_client)
    assert len(store) == store.max_sessions
    assert "reload the page" in refused(team_client.get(f"/api/sessions/{first}/state"), 404)


def test_a_trained_run_shows_its_q_maps_and_acts_greedily(tiny_run):
    from marl_agents.evaluate import load_policy
    from marl_agents.trainer import make_env

    config, policy, _ = load_policy(tiny_run)
    env = make_env(config)
    observations, infos = env.reset(seed=SEED)
    agent = env.agents[0]
    expected = policy.learner(agent).greedy_action(policy.acting_state(agent, observations[agent], infos[agent],
                                                                       ground_truth=False))  # fmt: skip
    env.close()
    with TestClient(create_app(resolve_source(tiny_run), seed=SEED)) as client:
        sid, state = open_session(client)
        assert state["policies"] == ["trained", "random"] and state["has_q"]
        assert state["label"].startswith(config.experiment)
        greedy = state["greedy"]
        assert (greedy["channel"] * 96 + greedy["row"]) * 96 + greedy["col"] == expected
        assert greedy["range"][0] <= greedy["q"] == greedy["range"][1]
        tiles = [decode(client.get(f"/api/sessions/{sid}/picture/q{c}.png").content) for c in (0, 1)]
        assert all(t.shape == (288, 288, 3) for t in tiles) and not np.array_equal(tiles[0], tiles[1])
        assert decode(client.get(f"/api/sessions/{sid}/picture/q_scale.png").content).shape[0] == 288
        assert "no picture 'q2'" in refused(client.get(f"/api/sessions/{sid}/picture/q2.png"))
        client.post(f"/api/sessions/{sid}/settings", json={"epsilon": 0})
        stepped = client.post(f"/api/sessions/{sid}/step").json()
        taken = stepped["agents"][0]["last_action"]
        assert (taken["channel"], taken["row"], taken["col"], taken["by"]) == (
            greedy["channel"], greedy["row"], greedy["col"], "trained")  # fmt: skip
        # The random policy on the same seeded episode: the same start, other actions.
        scene = client.get(f"/api/sessions/{sid}/picture/scene.png").content
        client.post(f"/api/sessions/{sid}/settings", json={"policy": "random"})
        reset = client.post(f"/api/sessions/{sid}/reset", json={"seed": SEED}).json()
        assert reset["decisions"] == 0 and reset["policy"] == "random" and reset["greedy"] == greedy
        assert client.get(f"/api/sessions/{sid}/step").status_code == 405
        assert client.post(f"/api/sessions/{sid}/step").json()["agents"][0]["last_action"]["by"] == "random"
        assert client.get(f"/api/sessions/{sid}/picture/scene.png").content != scene


def test_the_server_answers_while_a_session_steps(monkeypatch):
    release, entered = threading.Event(), threading.Event()
    real_step = InspectorSession.step

    def slow_step(self):
        entered.set()
        release.wait(20)
        real_step(self)

    monkeypatch.setattr(InspectorSession, "step", slow_step)
    with server.start("rescue_1-small_empty-base", seed=0, port=0) as running:

        def call(path: str, method: str = "GET") -> dict:
            request = urllib.request.Request(running.url + path.lstrip("/"), method=method, data=b"" if method ==
                                             "POST" else None)  # fmt: skip
            with urllib.request.urlopen(request, timeout=60) as response:
                return json.loads(response.read())

        first, second = call("/api/sessions", "POST")["session"], call("/api/sessions", "POST")["session"]
        stepping = threading.Thread(target=call, args=(f"/api/sessions/{first}/step", "POST"))
        stepping.start()
        assert entered.wait(20)
        started = time.monotonic()
        assert call("/api/health")["sessions"] == 2
        assert call(f"/api/sessions/{second}/state")["decisions"] == 0  # another page, served meanwhile
        assert time.monotonic() - started < 10
        assert stepping.is_alive()  # the first page's step is still running
        release.set()
        stepping.join(30)
        assert call(f"/api/sessions/{first}/state")["decisions"] == 1


def test_the_command_refuses_bad_input_in_one_line(tmp_path, capsys):
    def refusal(argv: list[str]) -> str:
        try:
            status = server.main(argv)
        except SystemExit as exit_:  # argparse's own refusals (CommandParser: one line, status 2)
            status = exit_.code
        assert status == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("marl-inspect: ") and "Traceback" not in err
        return err

    assert "neither a run folder nor an experiment name (did you mean 'rescue_1-small_empty-base'" in refusal(
        ["rescue_1-small_empty-bas"]
    )
    assert "not a run folder: it has no config.yaml" in refusal([str(tmp_path)])
    with socket.socket() as taken:
        taken.bind((server.HOST, 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        assert f"port {port} on 127.0.0.1 is in use" in refusal(["rescue_1-small_empty-base", "--port", str(port)])
    assert "out of range" in refusal(["rescue_1-small_empty-base", "--port", "70000"])


def test_a_run_folder_without_a_policy_snapshot_is_refused(tiny_run, tmp_path, capsys):
    (tmp_path / "config.yaml").write_text((tiny_run / "config.yaml").read_text())
    assert server.main([str(tmp_path), "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "has no policy snapshot" in err


def test_the_end_of_an_episode_is_shown_and_a_further_step_refused():
    from marl_agents.errors import InspectorError
    from marl_agents.inspector.sources import Source

    source = Source(
        "rescue_1, two decisions",
        lambda: sim_env.parallel_env("rescue_1-small_empty-base", render_mode="rgb_array", max_cycles=2),
    )
    session = InspectorSession(source, seed=0)
    try:
        session.step()
        session.step()
        state = session.state()
        assert state["outcome"].startswith("truncated") and state["ready"] is None and state["decisions"] == 2
        assert state["selected"] == "rescue_0" and state["reward_terms"] is not None  # delivered at the end
        with pytest.raises(InspectorError, match="the episode is over"):
            session.step()
        with pytest.raises(InspectorError, match="the episode is over"):
            session.click("rescue_0", 0, 10, 10)
        session.reset(0)
        assert session.state()["outcome"] is None and session.state()["decisions"] == 0
    finally:
        session.close()
