"""deploy.security: the grants, the ACL block, the generated files (no network)."""

from __future__ import annotations

import argparse
import json
import stat

import pytest
import zenoh

from deploy import security
from deploy.graph import agent_name, minimal
from deploy.security import (
    Credentials,
    Grant,
    access_control,
    agent_grant,
    generate,
    secured_router_config,
)
from deploy.topology import chain, mesh

SWARM = "s1"
N = 4
USERS = minimal(SWARM, N).users()
ALL_MESSAGES = {
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
}


def allowed(acl: dict, user: str, flow: str, message: str, key: str) -> bool:
    """What the router decides for ``user`` under ``acl`` (default deny, allow rules only).

    A rule covers a message when one of its key expressions includes the message's.
    """
    policy = next(p for p in acl["policies"] if user in p["subjects"])
    rules = {rule["id"]: rule for rule in acl["rules"]}
    return any(
        flow in rule["flows"]
        and message in rule["messages"]
        and any(zenoh.KeyExpr(k).includes(key) for k in rule["key_exprs"])
        for rule in map(rules.__getitem__, policy["rules"])
    )


@pytest.fixture(scope="module")
def acl() -> dict:
    return access_control(SWARM, USERS)


def key(suffix: str) -> str:
    return f"anicov/{SWARM}/{suffix}"


# -- the policy ----------------------------------------------------------------------------


def test_one_user_per_process():
    assert list(USERS) == [
        "recorder",
        "view",
        "agent-0",
        "agent-1",
        "agent-2",
        "agent-3",
        "tracker",
        "world",
        "launcher",
    ]


def test_the_view_reads_everything_and_may_publish_or_ask_nothing(acl):
    for key_expr in ("**", "truth", "poses/*/*", "status/*", "sensor/*/*/*", "event"):
        assert allowed(acl, "view", "ingress", "declare_subscriber", key(key_expr))
    for suffix in ("truth", "poses/0/0", "status/2", "sensor/1/1/2", "event"):
        assert allowed(acl, "view", "egress", "put", key(suffix))
    assert allowed(acl, "view", "ingress", "declare_liveliness_subscriber", key("alive/*"))
    assert allowed(acl, "view", "egress", "liveliness_token", key("alive/2"))
    for suffix in ("cmd/2", "event", "truth", "poses/0/0", "status/2", "sensor/1/1/2"):
        assert not allowed(acl, "view", "ingress", "put", key(suffix))
    for message in ("query", "declare_queryable", "liveliness_token", "liveliness_query"):
        assert not allowed(acl, "view", "ingress", message, key("sensor/1/1/2"))
        assert not allowed(acl, "view", "ingress", message, key("alive/2"))


@pytest.mark.parametrize(
    "user, suffix, expected",
    [
        ("world", "truth", True),
        ("world", "world/status", True),
        ("world", "cmd/2", False),
        ("tracker", "poses/3/4", True),
        ("tracker", "truth", False),
        ("agent-2", "cmd/2", True),
        ("agent-2", "status/2", True),
        ("agent-2", "cmd/3", False),
        ("agent-2", "status/3", False),
        ("agent-2", "poses/0/0", False),
        ("agent-2", "truth", False),
        ("agent-2", "event", False),
        ("agent-2", "sensor/1/1/2", True),
        ("agent-2", "sensor/0/4/2", True),
        ("agent-2", "sensor/1/1/3", False),
        ("agent-2", "sensor/1/1/*", False),
        ("world", "sensor/1/1/2", False),
        ("tracker", "sensor/1/1/2", False),
        ("launcher", "event", True),
        ("launcher", "cmd/2", False),
        ("recorder", "event", False),
        ("view", "event", False),
        ("view", "cmd/2", False),
    ],
)
def test_who_may_publish_what(acl, user, suffix, expected):
    assert allowed(acl, user, "ingress", "put", key(suffix)) is expected


@pytest.mark.parametrize(
    "user, key_expr, expected",
    [
        ("world", "cmd/*", True),
        ("world", "truth", False),
        ("tracker", "truth", True),
        ("tracker", "cmd/*", False),
        ("agent-2", "poses/*/*", True),
        ("agent-2", "poses/1/2", True),
        ("agent-2", "truth", False),
        ("agent-2", "cmd/*", False),
        ("agent-2", "**", False),
        ("agent-2", "sensor/1/1/*", True),
        ("agent-2", "sensor/*/*/*", True),
        ("agent-2", "sensor/**", False),
        ("world", "sensor/*/*/*", False),
        ("tracker", "sensor/*/*/*", False),
        ("launcher", "**", True),
        ("recorder", "status/*", True),
    ],
)
def test_who_may_subscribe_to_what(acl, user, key_expr, expected):
    declared = allowed(acl, user, "ingress", "declare_subscriber", key(key_expr))
    assert declared is expected


def test_a_subscription_receives_the_samples_it_covers(acl):
    assert allowed(acl, "agent-2", "egress", "put", key("poses/1/2"))
    assert allowed(acl, "agent-2", "egress", "put", key("sensor/1/1/3"))
    assert not allowed(acl, "agent-2", "egress", "put", key("truth"))
    assert allowed(acl, "recorder", "egress", "put", key("cmd/3"))
    for user in ("launcher", "recorder"):  # their everything covers the sensor states
        assert allowed(acl, user, "ingress", "declare_subscriber", key("sensor/*/*/*"))
        assert allowed(acl, user, "egress", "put", key("sensor/1/1/3"))


@pytest.mark.parametrize(
    "suffix, expected",
    [
        ("sensor/1/1/2", True),
        ("sensor/0/4/2", True),
        ("sensor/1/1/3", False),
        ("sensor/1/1/*", False),
        ("sensor/*/*/*", False),
        ("status/2", False),
        ("alive/2", False),
    ],
)
def test_agents_answer_queries_for_their_own_sensor_keys_only(acl, suffix, expected):
    assert allowed(acl, "agent-2", "ingress", "declare_queryable", key(suffix)) is expected
    assert allowed(acl, "agent-2", "ingress", "reply", key(suffix)) is expected


def test_agents_query_the_sensor_keys_and_are_asked_the_same(acl):
    for selector in ("sensor/1/1/*", "sensor/*/*/*", "sensor/1/1/3"):
        assert allowed(acl, "agent-2", "ingress", "query", key(selector))
        # the router checks the queryable's egress with the query's key expression
        assert allowed(acl, "agent-2", "egress", "query", key(selector))
    assert allowed(acl, "agent-2", "egress", "reply", key("sensor/1/1/3"))
    for selector in ("**", "sensor/**", "poses/*/*", "status/3", "alive/3"):
        assert not allowed(acl, "agent-2", "ingress", "query", key(selector))
        assert not allowed(acl, "agent-2", "egress", "query", key(selector))
    assert not allowed(acl, "agent-2", "egress", "reply", key("status/3"))


def test_only_agents_query_or_answer(acl):
    for user in ("world", "tracker", "launcher", "recorder", "view"):
        for flow in ("ingress", "egress"):
            for message in ("query", "reply", "declare_queryable"):
                assert not allowed(acl, user, flow, message, key("sensor/1/1/2"))


def test_agent_2s_sensor_rules():
    entries = USERS["agent-2"].entries(SWARM)
    own, every = key("sensor/*/*/2"), key("sensor/*/*/*")
    assert own in entries[("ingress", "put")]
    assert every in entries[("ingress", "declare_subscriber")]
    assert every in entries[("egress", "put")]
    assert entries[("ingress", "declare_queryable")] == (own,)
    assert entries[("ingress", "reply")] == (own,)
    assert entries[("egress", "query")] == (every,)
    assert entries[("ingress", "query")] == (every,)
    assert entries[("egress", "reply")] == (every,)
    assert ("egress", "declare_queryable") not in entries  # not needed (module docstring)


def test_a_queryable_grant_names_the_queries_it_receives():
    with pytest.raises(ValueError, match="incoming_queries"):
        Grant(queryable=(key("sensor/*/*/2"),))
    with pytest.raises(ValueError, match="incoming_queries"):
        Grant(incoming_queries=(key("sensor/*/*/*"),))


def test_publishers_see_every_subscription_of_the_swarm_and_only_them(acl):
    for user in ("world", "tracker", "launcher", "agent-2"):
        for declared in ("cmd/*", "**", "poses/*/*", "truth"):
            assert allowed(acl, user, "egress", "declare_subscriber", key(declared))
        assert not allowed(acl, user, "egress", "declare_subscriber", "anicov/other/**")
    assert not allowed(acl, "recorder", "egress", "declare_subscriber", key("**"))


def test_liveliness_only_for_ones_own_id(acl):
    assert allowed(acl, "agent-2", "ingress", "liveliness_token", key("alive/2"))
    assert not allowed(acl, "agent-2", "ingress", "liveliness_token", key("alive/3"))
    assert allowed(acl, "agent-2", "ingress", "liveliness_query", key("alive/2"))
    assert not allowed(acl, "agent-2", "ingress", "liveliness_query", key("alive/*"))
    for user in ("agent-3", "launcher", "recorder"):
        assert allowed(acl, user, "ingress", "declare_liveliness_subscriber", key("alive/*"))
        assert allowed(acl, user, "egress", "liveliness_token", key("alive/2"))
    for user in ("world", "tracker", "launcher", "recorder"):
        assert not allowed(acl, user, "ingress", "liveliness_token", key("alive/2"))


def test_nothing_outside_the_swarm_no_deletes_and_queries_on_sensors_only(acl):
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    queries = {"query", "reply", "declare_queryable"}
    for rule in acl["rules"]:
        assert rule["permission"] == "allow"
        assert all(k.startswith(f"anicov/{SWARM}/") for k in rule["key_exprs"]), rule
        assert set(rule["messages"]) <= ALL_MESSAGES - {"delete"}, rule
        if set(rule["messages"]) & queries:
            assert all(k.startswith(f"anicov/{SWARM}/sensor/") for k in rule["key_exprs"]), rule


def test_every_policy_names_existing_rules_and_one_subject(acl):
    rule_ids = [rule["id"] for rule in acl["rules"]]
    assert len(rule_ids) == len(set(rule_ids))
    subjects = {subject["id"]: subject for subject in acl["subjects"]}
    for policy in acl["policies"]:
        assert set(policy["rules"]) <= set(rule_ids)
        (subject,) = policy["subjects"]
        assert subjects[subject]["usernames"] == [subject]


def test_zenoh_accepts_the_router_config(acl, tmp_path):
    zenoh.Config.from_json5(json.dumps(secured_router_config(tmp_path / "users.txt", acl)))


def test_an_empty_grant_allows_nothing():
    assert Grant().entries(SWARM) == {}


@pytest.mark.parametrize(
    "robot, field",
    [(-1, "integers"), (True, "integers"), ("2", "integers")],
)
def test_bad_robot_ids_are_named(robot, field):
    with pytest.raises(ValueError, match=f"robots: expected .*{field}"):
        agent_grant(SWARM, robot)


def test_a_bad_swarm_name_is_refused():
    with pytest.raises(ValueError, match="swarm"):
        minimal("a/b", N).users()


# -- the files -----------------------------------------------------------------------------


def _mode(path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_files_are_private_and_consistent(tmp_path):
    files = generate(tmp_path / "sec", SWARM, USERS)
    assert _mode(files.folder) == 0o700
    written = [
        files.router,
        files.dictionary,
        *files.clients.values(),
        files.ca,
        *(path for name in ["router", *files.clients] for path in files.tls_files(name)),
    ]
    assert sorted(p.name for p in files.folder.iterdir()) == sorted(p.name for p in written)
    assert all(_mode(path) == 0o600 for path in written)
    dictionary = dict(line.split(":") for line in files.dictionary.read_text().splitlines())
    assert set(dictionary) == set(files.clients) == set(USERS)
    for user, path in files.clients.items():
        usrpwd = json.loads(path.read_text())["transport"]["auth"]["usrpwd"]
        assert usrpwd == {"user": user, "password": dictionary[user]}
        zenoh.Config.from_file(path)
    assert len(set(dictionary.values())) == len(dictionary)
    assert all(len(password) >= 32 for password in dictionary.values())
    router = json.loads(files.router.read_text())
    assert router["transport"]["auth"]["usrpwd"] == {"dictionary_file": str(files.dictionary)}
    zenoh.Config.from_file(files.router)


def test_regenerating_replaces_passwords_and_tightens_modes(tmp_path):
    first = generate(tmp_path, SWARM, USERS)
    before = first.dictionary.read_text()
    first.dictionary.chmod(0o644)
    second = generate(tmp_path, SWARM, USERS)
    assert second.dictionary.read_text() != before
    assert _mode(second.dictionary) == 0o600


def test_an_unknown_user_is_named(tmp_path):
    files = generate(tmp_path, SWARM, USERS)
    assert files.client(agent_name(2)).name == "agent-2.json5"
    with pytest.raises(KeyError, match="agent-9.*expected one of"):
        files.client("agent-9")


def test_passwords_stay_out_of_reprs():
    assert "hunter2" not in repr(Credentials("world", "hunter2"))


def test_command_line(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    security.add_arguments(parser)
    args = parser.parse_args(
        ["--swarm", SWARM, "--scenario", "experiment-6.2", "--out", str(tmp_path)]
    )
    assert security.run(args) == 0
    assert "agent-2" in capsys.readouterr().out
    assert (tmp_path / "agent-2.json5").exists()
    bad = parser.parse_args(["--swarm", SWARM, "--scenario", "no-such", "--out", str(tmp_path)])
    assert security.run(bad) == 2
    assert "no-such" in capsys.readouterr().err


def test_existing_files_are_found_again(tmp_path):
    written = generate(tmp_path, SWARM, USERS)
    found = security.existing(tmp_path, ["world", "agent-3"])
    assert found == written
    with pytest.raises(ValueError, match=r"no credentials for \['agent-9'\]"):
        security.existing(tmp_path, ["agent-9"])
    with pytest.raises(ValueError, match="router.json5"):
        security.existing(tmp_path / "elsewhere")


def test_the_router_may_see_the_dictionary_elsewhere(tmp_path):
    files = generate(tmp_path, SWARM, USERS, dictionary_path="/secrets/users.txt")
    usrpwd = json.loads(files.router.read_text())["transport"]["auth"]["usrpwd"]
    assert usrpwd == {"dictionary_file": "/secrets/users.txt"}
    assert files.dictionary == tmp_path.resolve() / "users.txt"


# -- several routers -------------------------------------------------------------------------


def test_each_router_admits_only_its_own_hosts_users_and_the_routers_that_dial_it(tmp_path):
    topology = mesh(3, 4)  # agents 0, 1 on router 0, agent 2 on 1, agent 3 on 2
    files = _routers(tmp_path, topology)
    assert _mode(files.folder) == 0o700
    assert all(_mode(p) == 0o600 for p in files.folder.iterdir())
    assert [p.name for p in files.routers] == ["router-0.json5", "router-1.json5", "router-2.json5"]
    assert (files.router, files.dictionary) == (files.routers[0], files.dictionaries[0])
    users = [
        [line.partition(":")[0] for line in path.read_text().splitlines()]
        for path in files.dictionaries
    ]
    assert users == [
        [
            "recorder",
            "view",
            "agent-0",
            "agent-1",
            "tracker",
            "world",
            "launcher",
            "router-1",
            "router-2",
        ],
        ["agent-2", "router-2"],
        ["agent-3"],
    ]
    passwords = {}
    for path in files.dictionaries:
        for line in path.read_text().splitlines():
            user, _, password = line.partition(":")
            assert passwords.setdefault(user, password) == password  # one password per user
    for k, path in enumerate(files.routers):
        config = json.loads(path.read_text())
        assert config["id"] == files.zids[k]
        usrpwd = config["transport"]["auth"]["usrpwd"]
        assert usrpwd["user"] == f"router-{k}"
        assert usrpwd["dictionary_file"] == str(files.dictionaries[k])
        if k:  # router k presents its own password to the routers it dials
            assert usrpwd["password"] == passwords[f"router-{k}"]
        zenoh.Config.from_file(path)
    for user, path in files.clients.items():
        usrpwd = json.loads(path.read_text())["transport"]["auth"]["usrpwd"]
        assert usrpwd == {"user": user, "password": passwords[user]}


def test_a_peer_router_is_known_by_user_and_id_where_it_dials_and_by_id_where_it_is_dialled(
    tmp_path,
):
    files = _routers(tmp_path, mesh(3, 4))
    acls = [json.loads(path.read_text())["access_control"] for path in files.routers]
    subjects = [
        {s["id"]: {k: v for k, v in s.items() if k != "id"} for s in acl["subjects"]}
        for acl in acls
    ]
    zid = files.zids
    assert subjects[0]["router-1"] == {"usernames": ["router-1"], "zids": [zid[1]]}
    assert subjects[0]["router-2"] == {"usernames": ["router-2"], "zids": [zid[2]]}
    assert subjects[1]["router-0"] == {"zids": [zid[0]]}  # router 1 dials router 0
    assert subjects[1]["router-2"] == {"usernames": ["router-2"], "zids": [zid[2]]}
    assert subjects[2]["router-0"] == {"zids": [zid[0]]}
    assert subjects[2]["router-1"] == {"zids": [zid[1]]}
    assert set(subjects[2]) == {"router-0", "router-1", "agent-3"}


@pytest.mark.parametrize("message", sorted(security.ROUTER_PEER_MESSAGES))
def test_a_peer_router_relays_the_swarm_both_ways(tmp_path, message):
    files = _routers(tmp_path, chain(2, 4))
    acl = json.loads(files.routers[0].read_text())["access_control"]
    for flow in ("ingress", "egress"):
        assert allowed(acl, "router-1", flow, message, key("cmd/3"))
        assert not allowed(acl, "router-1", flow, message, "anicov/other/cmd/3")
    for never in ("delete", "declare_liveliness_subscriber", "liveliness_query"):
        assert not allowed(acl, "router-1", "ingress", never, key("alive/3"))


def test_router_ids_are_random_and_valid_for_zenoh():
    zids = {security.new_zid() for _ in range(200)}
    assert len(zids) == 200
    for zid in zids:
        assert len(zid) == 32 and zid[0] != "0" and int(zid, 16)
    config = zenoh.Config()
    config.insert_json5("id", json.dumps(next(iter(zids))))


def _routers(folder, topology):
    graph = minimal(SWARM, N)
    return security.generate_routers(
        folder, SWARM, graph.users(), topology, graph.hosts(topology.host)
    )
