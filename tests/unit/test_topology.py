"""deploy.topology: who joins which router, which router dials which (no network)."""

from __future__ import annotations

import pytest

from anicov.fields import InputError
from deploy.graph import minimal
from deploy.topology import Topology, chain, is_router, mesh, router_index, router_name


def test_host_0_holds_the_world_tracker_recorder_and_the_first_agents():
    topology = chain(3, 4)
    assert [topology.host(r) for r in range(4)] == [0, 0, 1, 2]
    hosts = minimal("s", 4).hosts(topology.host)
    for name in ("world", "tracker", "recorder", "launcher", "view"):
        assert hosts[name] == 0
    assert [hosts[f"agent-{r}"] for r in range(4)] == [0, 0, 1, 2]
    assert [topology.robots_of(k) for k in range(3)] == [[0, 1], [2], [3]]
    assert router_index("router-2") == 2


@pytest.mark.parametrize("routers, robots", [(1, 1), (2, 3), (3, 3), (3, 10), (7, 60)])
def test_every_host_gets_a_contiguous_block_of_agents(routers, robots):
    topology = mesh(routers, robots)
    blocks = [topology.robots_of(k) for k in range(routers)]
    assert [r for block in blocks for r in block] == list(range(robots))
    sizes = [len(block) for block in blocks]
    assert min(sizes) >= 1 and max(sizes) - min(sizes) <= 1


def test_chain_and_mesh_links():
    assert chain(3, 4).links == ((1, 0), (2, 1))
    assert mesh(3, 4).links == ((1, 0), (2, 0), (2, 1))
    topology = mesh(3, 4)
    assert topology.dials(2) == [0, 1] and topology.dialled_by(0) == [1, 2]
    assert topology.names == ["router-0", "router-1", "router-2"]


@pytest.mark.parametrize("routers", [0, 5, -1])
def test_the_number_of_routers_is_checked_against_the_robots(routers):
    with pytest.raises(
        InputError,
        match=r"--routers: expected an integer from 1 to the "
        r"number of robots \(4\), got",
    ):
        chain(routers, 4)


def test_bad_links_and_names_are_refused():
    with pytest.raises(ValueError, match="distinct routers"):
        Topology(2, 4, ((0, 0),))
    with pytest.raises(ValueError, match="at most once"):
        Topology(2, 4, ((0, 1), (1, 0)))
    with pytest.raises(ValueError, match="router-<k>"):
        router_index("camera")
    assert is_router(router_name(3)) and not is_router("router-x") and not is_router("agent-1")
