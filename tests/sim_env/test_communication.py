"""The radio between broadcasts and receivers: each parameter on exact small cases, determinism, the perfect radio
equal bit for bit to the paper's channel, and packet traces and registered drop models."""

from __future__ import annotations

import numpy as np
import pytest

import sim_env
from sim_env.geometry.grid import MapGrid
from sim_env.infos import info_keys, intention_path, received_paths
from sim_env.intention import (
    DROP_MODELS,
    Broadcast,
    Channel,
    CommunicationConfig,
    age_map,
    binary_map,
    line_of_sight,
    simplify_path,
)

PATH = np.array([[0.0, 0.0], [0.5, 0.0]], np.float32)
FAR = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 0.3]])  # agents 0, 1 (2 m away), 2 (0.3 m away)


class Scripted:
    """A drop model that delivers by a fixed list of flags, one per (message, link) in the order asked."""

    def __init__(self, flags):
        self.flags = list(flags)
        self.asked = []

    def reset(self, rng, num_agents):
        pass

    def delivered(self, sender, receiver, tick):
        self.asked.append((sender, receiver, tick))
        return self.flags.pop(0)


def _channel(n=3, occupancy=None, **fields) -> Channel:
    grid = MapGrid(3.0, 3.0, 16)
    channel = Channel(CommunicationConfig(**fields), n)
    channel.reset(np.random.default_rng(0), grid, np.zeros(grid.shape, np.uint8) if occupancy is None else occupancy)
    return channel


def _path(received):
    return None if received is None or received.broadcast is None else received.broadcast.path


def test_the_perfect_radio_delivers_every_message_at_once():
    channel = _channel()
    b = Broadcast(0, PATH)
    channel.send(0, 7, b, FAR)
    inbox = channel.inbox(1, 7)
    assert inbox[0].broadcast is b and inbox[0].age == 0 and inbox[1] is None and inbox[2] is None
    assert channel.inbox(2, 9)[0].age == 2
    channel.send(0, 9, None, FAR)  # the action ended: the receivers stop drawing it
    assert channel.inbox(1, 9)[0].broadcast is None and channel.inbox(2, 9)[0].broadcast is None
    assert list(channel.delivered) == [0, 2, 2] and list(channel.lost) == [0, 0, 0]


def test_a_dropped_message_leaves_the_previous_one_in_place():
    channel = _channel()
    channel.drops = Scripted([True, True, False, True])  # message 1 reaches both; message 2 is lost on 0 -> 1
    first, second = Broadcast(0, PATH), Broadcast(0, PATH[::-1].copy())
    channel.send(0, 0, first, FAR)
    channel.send(0, 5, second, FAR)
    assert _path(channel.inbox(1, 5)[0]) is first.path and channel.inbox(1, 5)[0].age == 5
    assert _path(channel.inbox(2, 5)[0]) is second.path
    assert channel.lost[1] == 1 and channel.lost[2] == 0
    assert channel.drops.asked == [(0, 1, 0), (0, 2, 0), (0, 1, 5), (0, 2, 5)]  # every link, in agent order


def test_latency_delays_a_message_by_exactly_that_many_ticks():
    channel = _channel(latency=30)
    channel.send(0, 100, Broadcast(0, PATH), FAR)
    assert channel.inbox(1, 129)[0] is None
    received = channel.inbox(1, 130)[0]
    assert received is not None and received.age == 30
    channel.send(0, 140, None, FAR)  # the end of the action is late too
    assert channel.inbox(1, 169)[0].broadcast is not None and channel.inbox(1, 170)[0].broadcast is None


def test_out_of_range_never_arrives():
    channel = _channel(range=1.0)
    channel.send(0, 0, Broadcast(0, PATH), FAR)
    assert channel.inbox(1, 10**6)[0] is None  # 2 m away
    assert channel.inbox(2, 0)[0] is not None  # 0.3 m away
    assert list(channel.lost) == [0, 1, 0]


def test_walls_block_messages_only_with_line_of_sight():
    grid = MapGrid(3.0, 3.0, 16)
    wall = np.zeros(grid.shape, np.uint8)
    wall[:, grid.cell((1.0, 0.0))[1]] = 1  # a wall one cell thick across the room at x = 1 m
    assert not line_of_sight(grid, wall, (0.0, 0.0), (2.0, 0.0)) and line_of_sight(grid, wall, (0.0, 0.0), (0.0, 0.3))
    for los, arrives in ((True, False), (False, True)):
        channel = _channel(occupancy=wall, line_of_sight=los)
        channel.send(0, 0, Broadcast(0, PATH), FAR)
        assert (channel.inbox(1, 0)[0] is not None) is arrives
        assert channel.inbox(2, 0)[0] is not None


def test_long_paths_are_simplified_to_the_budget_not_cut():
    path = np.array([[0, 0], [1, 0.01], [2, 0], [2, 2], [2.03, 3], [2, 4]], np.float32)
    assert simplify_path(path, 6) is path
    np.testing.assert_array_equal(simplify_path(path, 4), path[[0, 2, 4, 5]])  # the flattest corners go first
    np.testing.assert_array_equal(simplify_path(path, 2), path[[0, 5]])
    channel = _channel(max_waypoints=3)
    channel.send(0, 0, Broadcast(0, path), FAR)
    np.testing.assert_array_equal(_path(channel.inbox(1, 0)[0]), path[[0, 2, 5]])


def test_age_map_draws_each_path_at_its_age():
    grid = MapGrid(1.0, 1.0, 16)
    a, b = np.array([[-0.4, 0.2], [0.4, 0.2]]), np.array([[-0.4, -0.2], [0.4, -0.2]])
    image = age_map([a, b], [0, 480], grid, 960, thickness=1)
    np.testing.assert_array_equal(image, binary_map([b], grid, 0.5, thickness=1))  # the fresh one draws nothing
    assert age_map([a], [5000], grid, 960).max() == 1.0  # clipped


def test_bernoulli_drops_and_their_seed():
    def lost(drop, seed):
        channel = Channel(CommunicationConfig(drop=drop), 4)
        channel.reset(np.random.default_rng(seed), MapGrid(3.0, 3.0, 16), np.zeros((48, 48), np.uint8))
        for tick in range(200):
            channel.send(tick % 4, tick, None, np.zeros((4, 2)))
        return channel.lost.copy()

    assert lost(0.0, 0).sum() == 0 and lost(1.0, 0).sum() == 600
    assert 240 < lost(0.5, 0).sum() < 360
    np.testing.assert_array_equal(lost(0.5, 1), lost(0.5, 1))
    assert not np.array_equal(lost(0.5, 1), lost(0.5, 2))


def test_a_packet_trace_is_replayed_on_every_link(tmp_path):
    trace = tmp_path / "radio.txt"
    trace.write_text("# delivered (1) or dropped (0), one per message\n1 1 0\n0\n")
    channel = Channel(CommunicationConfig(drop_model="trace", trace=str(trace)), 3)
    channel.reset(np.random.default_rng(0), MapGrid(3.0, 3.0, 16), np.zeros((48, 48), np.uint8))
    for tick in range(8):  # twice round the trace on each link, from whatever offset
        channel.send(0, tick, None, FAR)
    assert list(channel.lost) == [0, 4, 4]
    bad = tmp_path / "bad.txt"
    bad.write_text("1 0 yes\n")
    with pytest.raises(sim_env.InvalidConfigError, match=r"bad.txt, line 1: 'yes' is not a flag"):
        CommunicationConfig(drop_model="trace", trace=str(bad))
    with pytest.raises(sim_env.InvalidConfigError, match="cannot read the communication trace"):
        CommunicationConfig(drop_model="trace", trace=str(tmp_path / "missing.txt"))


class EveryOther:
    """A user's drop model: every second message on each link is lost."""

    def __init__(self, config):
        pass

    def reset(self, rng, num_agents):
        self.count = np.zeros((num_agents, num_agents), int)

    def delivered(self, sender, receiver, tick):
        self.count[sender, receiver] += 1
        return bool(self.count[sender, receiver] % 2)


if "test_every_other" not in DROP_MODELS:
    DROP_MODELS.register("test_every_other", EveryOther)


def test_a_registered_drop_model_is_used_by_name():
    channel = _channel(drop_model="test_every_other")
    for tick in range(6):
        channel.send(1, tick, None, FAR)
    assert list(channel.lost) == [3, 0, 3]


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"drop": 1.5}, "drop must be a probability"),
        ({"dropp": 0.1}, "unknown communication key 'dropp'"),
        ({"drop_model": "gilbert"}, "unknown drop model 'gilbert'"),
        ({"drop_model": "trace"}, "needs trace="),
        ({"latency": -1}, "latency must be an integer >= 0"),
        ({"range": -2.0}, "range must be metres >= 0"),
        ({"max_waypoints": 1}, "max_waypoints must be an integer >= 2"),
        ({"rebroadcast_period": 0}, "rebroadcast_period must be an integer >= 1"),
    ],
)
def test_bad_communication_settings_are_refused_by_name(fields, message):
    with pytest.raises(sim_env.SimEnvError, match=message):
        sim_env.env_config(team="lifting_2", intention="ramp", communication=fields)


def test_the_age_channel_needs_an_intention_map():
    with pytest.raises(sim_env.InvalidConfigError, match="age_channel"):
        sim_env.env_config(team="lifting_2", communication={"age_channel": True})
    config = sim_env.env_config("lifting_4-small_empty-ours", communication={"age_channel": True})
    assert config.communication == CommunicationConfig(age_channel=True)
    assert config.communication.range is None and CommunicationConfig(range=float("inf")).range is None


# -- in the env ------------------------------------------------------------------------------------------------
ENV = {"team": "lifting_3", "layout": "small_empty", "intention": "ramp", "history": True,
       "intention_channels": "spatial", "partial_observations": False}  # fmt: skip


def _rollout(steps=40, seed=3, **kwargs):
    env = sim_env.parallel_env(**{**ENV, **kwargs})
    rng = np.random.default_rng(0)
    observations, infos = env.reset(seed=seed)
    out = [(observations, infos)]
    try:
        for _ in range(steps):
            actions = {a: int(rng.integers(env.action_space(a).n)) for a in env.agents if infos[a]["ready"]}
            observations, _, _, _, infos = env.step(actions)
            out.append((observations, infos))
            if not env.agents:
                observations, infos = env.reset()
                out.append((observations, infos))
        return out, env.channel_names()
    finally:
        env.close()


@pytest.fixture(scope="module")
def paper():
    return _rollout()


def test_the_perfect_radio_gives_the_paper_s_observations_bit_for_bit(paper):
    radio, names = _rollout(communication={})
    assert names == paper[1]
    for (obs_a, info_a), (obs_b, info_b) in zip(paper[0], radio, strict=True):
        for agent in obs_a:
            assert obs_a[agent].tobytes() == obs_b[agent].tobytes()
            assert set(info_b[agent]) == set(info_keys(communication=True))
            assert set(info_a[agent]) == set(info_keys())
            for key in info_a[agent]:
                np.testing.assert_array_equal(info_a[agent][key], info_b[agent][key])
    # What each agent received is what the others sent (the busy ones), when they sent it.
    for _, infos in radio:
        agents = list(infos)
        for info in infos.values():
            for sender, path in received_paths(info).items():
                sent = intention_path(infos[agents[sender]])
                assert len(path) == 0 or np.array_equal(path, sent)


def test_the_same_seed_gives_the_same_deliveries_and_another_seed_others():
    radio = {"drop": 0.5, "latency": 20, "range": 0.8}

    def received(seed):
        rollout, _ = _rollout(steps=25, seed=seed, communication=radio)
        return [(a, info["received_intention_age"].tolist(), info["messages_lost"]) for _, infos in rollout
                for a, info in infos.items()]  # fmt: skip

    assert received(5) == received(5)
    assert received(5) != received(6)


def test_a_radio_that_drops_everything_leaves_the_intention_inputs_empty():
    rollout, names = _rollout(steps=25, communication={"drop": 1.0})
    channels = [names.index(n) for n in ("history", "intention", "intention_slot_0", "intention_slot_1")]
    for observations, infos in rollout:
        for agent, observation in observations.items():
            assert not observation[channels].any()
            assert infos[agent]["messages_received"] == 0 and (infos[agent]["received_intention_age"] == -1).all()
    assert sum(info["messages_lost"] for info in rollout[-1][1].values()) > 0


def test_rebroadcasts_resend_the_intention_and_renew_its_age():
    radio, _ = _rollout(communication={"rebroadcast_period": 50, "age_channel": True}, intention_channels=None)
    plain, _ = _rollout(communication={"age_channel": True}, intention_channels=None)
    ages = [age for _, infos in radio for info in infos.values() for age in info["received_intention_age"]]
    assert max(ages) <= 50  # every busy sender was heard from within the period
    assert max(age for _, infos in plain for info in infos.values() for age in info["received_intention_age"]) > 50
    last = radio[-1][1]
    assert sum(i["messages_received"] for i in last.values()) > sum(
        i["messages_received"] for i in plain[-1][1].values()
    )
    for (obs_a, _), (obs_b, _) in zip(radio, plain, strict=True):  # the same paths: the same intention maps
        for agent in obs_a:
            np.testing.assert_array_equal(obs_a[agent][:-1], obs_b[agent][:-1])


def test_the_age_channel_shows_a_late_message_s_age():
    rollout, names = _rollout(steps=20, communication={"latency": 96, "age_channel": True, "age_scale_ticks": 192},
                              intention_channels=None)  # fmt: skip
    assert names[-2:] == ("intention", "intention_age")
    values = {
        round(float(v), 6) for observations, _ in rollout for o in observations.values() for v in np.unique(o[-1])
    }
    assert values and min(values) == 0.0 and all(v == 1.0 or v >= 0.5 for v in values - {0.0})  # age >= 96 ticks
    assert len(values) > 1


def test_the_waypoint_budget_reaches_the_receivers_infos():
    rollout, _ = _rollout(steps=30, communication={"max_waypoints": 2})
    seen = 0
    for _, infos in rollout:
        for info in infos.values():
            for path in received_paths(info).values():
                assert len(path) in (0, 2)
                seen += len(path) == 2
    assert seen
