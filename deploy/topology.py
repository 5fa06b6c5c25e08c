"""Several routers: one per host, which process joins which, and which router dials which.

A swarm spread over ``K`` hosts has one Zenoh router per host, ``router-0`` ..
``router-{K-1}``, and every process is a client of its own host's router only:

- host 0 holds every process but the agents (the world, the tracker, the recorder, the
  launcher, the live view: :meth:`deploy.graph.RunGraph.hosts`): the simulator and the
  camera stand where the arena is;
- the agents are split into ``K`` contiguous blocks, agent ``i`` of ``n`` on host
  ``i * K // n`` (4 robots on 3 hosts: 0, 0, 1, 2), so every host has at least one robot
  (``K <= n``).

The routers connect to each other (``connect/endpoints``); a *link* ``(k, j)`` means
router ``k`` dials router ``j``. Zenoh's routers then route between them (link state),
and forward a message over a link only if a subscriber beyond it declared interest in
its key (docs/routers.md). Two shapes:

- :func:`chain`: router ``k`` dials ``k - 1`` (``anicov run --routers K`` on loopback; the
  routers of the ends can fail without cutting the others apart);
- :func:`mesh`: router ``k`` dials every ``j < k`` (``anicov compose --routers K``: any one
  router can fail and the others still reach each other).

The direction matters for authentication: Zenoh's user/password check authenticates the
dialling side only (:mod:`deploy.security`).
"""

from __future__ import annotations

from dataclasses import dataclass

from anicov.fields import InputError

ROUTER_PREFIX = "router-"


def router_name(router: int) -> str:
    """Process, service and user name of router ``router``: ``router-<k>``."""
    return f"{ROUTER_PREFIX}{router}"


def is_router(name: str) -> bool:
    """Whether process ``name`` is one of a topology's routers."""
    return name.startswith(ROUTER_PREFIX) and name.removeprefix(ROUTER_PREFIX).isdigit()


def router_index(name: str) -> int:
    """The index ``k`` of router ``router-<k>``."""
    if not is_router(name):
        raise ValueError(f"name: expected router-<k>, got {name!r}")
    return int(name.removeprefix(ROUTER_PREFIX))


@dataclass(frozen=True)
class Topology:
    """``routers`` routers, ``robots`` agents split over them, and the router links.

    Attributes
    ----------
    routers : int
        Number of routers (hosts), 1 to ``robots``.
    robots : int
        Number of agents (robot ids ``0 .. robots - 1``).
    links : tuple of (int, int)
        ``(k, j)``: router ``k`` dials router ``j``; each pair at most once.
    """

    routers: int
    robots: int
    links: tuple[tuple[int, int], ...]

    def __post_init__(self) -> None:
        if not 1 <= self.routers <= max(1, self.robots):
            raise InputError(
                f"--routers: expected an integer from 1 to the number of robots "
                f"({self.robots}), got {self.routers}"
            )
        pairs = [frozenset(link) for link in self.links]
        for k, j in self.links:
            if not (0 <= k < self.routers and 0 <= j < self.routers) or k == j:
                raise ValueError(
                    f"links: expected pairs of distinct routers below {self.routers}, got {(k, j)}"
                )
        if len(set(pairs)) != len(pairs):
            raise ValueError(f"links: expected each pair of routers at most once, got {self.links}")

    @property
    def names(self) -> list[str]:
        """``router-0`` .. ``router-{K-1}``."""
        return [router_name(k) for k in range(self.routers)]

    def host_of_robot(self, robot: int) -> int:
        """The host (router index) of agent ``robot``: ``robot * K // n``."""
        if not 0 <= robot < self.robots:
            raise ValueError(f"robot: expected an id in [0, {self.robots}), got {robot}")
        return robot * self.routers // self.robots

    def host(self, robot: int | None) -> int:
        """The host (router index) of agent ``robot``, or host 0 for any other process."""
        return 0 if robot is None else self.host_of_robot(robot)

    def robots_of(self, router: int) -> list[int]:
        """Robot ids whose agents are clients of ``router``."""
        return [r for r in range(self.robots) if self.host_of_robot(r) == router]

    def dials(self, router: int) -> list[int]:
        """Routers that ``router`` connects to."""
        return [j for k, j in self.links if k == router]

    def dialled_by(self, router: int) -> list[int]:
        """Routers that connect to ``router``."""
        return [k for k, j in self.links if j == router]


def chain(routers: int, robots: int) -> Topology:
    """Router ``k`` dials router ``k - 1``: ``0 <- 1 <- 2 ...``."""
    return Topology(routers, robots, tuple((k, k - 1) for k in range(1, routers)))


def mesh(routers: int, robots: int) -> Topology:
    """Router ``k`` dials every router ``j < k``: each pair linked once."""
    return Topology(routers, robots, tuple((k, j) for k in range(1, routers) for j in range(k)))
