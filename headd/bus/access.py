"""Who may do what on the daemon's bus: Zenoh's access control for the daemon and for a
router between it and its clients (docs/deployment.md, "Who may command the head")."""

from __future__ import annotations

from typing import Any

from headd.bus.messages import COMMANDS, LIVE
from headd.ros2.graph import ADMIN_SPACE

HISTORY = "@adv/pub/**"        # where zenoh-ext's advanced publishers answer for theirs


def access_control(prefix: str, users: list[str], operators: tuple[str, ...],
                   routers: tuple[str, ...] = (), published: tuple[str, ...] = (),
                   services: tuple[str, ...] = (), inputs: tuple[str, ...] = ()
                   ) -> dict[str, Any]:
    """Zenoh's ACL for the daemon: an allow-list on a default of deny.

    Zenoh refuses a session that does not log in (usrpwd), so every session that connects
    to the daemon has a user name. Every user may subscribe, ask for liveliness (ROS 2's
    graph, ``@ros2_lv/**``, included: reading it is watching) and receive what the daemon
    publishes under ``{prefix}/**`` and the key expressions ``published`` (its ROS 2
    topics and graph tokens, with [ros2]), and ask its publishers that keep a history for
    it (zenoh-ext's advanced publishers, under ``<key>/@adv/pub/**``); the commanders — the
    ``operators`` (every user when there are none) and the ``routers``, which log in to
    the daemon for their own clients — may also query the exact command keys and
    ``services`` (its ROS 2 services) and get the replies, and put on ``inputs`` (its ROS 2
    command topics, which the daemon subscribes to). Nothing else passes: no one
    publishes, deletes, declares a queryable or a liveliness token into the daemon. A rule
    matches a message whose key expression it includes, so an allow on exact keys lets no
    wildcard query through (a deny rule would have let through every wildcard it does not
    include)."""
    commanders = [u for u in users if u in operators or u in routers] if operators else users
    commands = [f"{prefix}/cmd/{name}" for name in COMMANDS] + list(services)
    # Each advanced publisher's token, cache and heartbeat are under a verbatim chunk of
    # its key; its cache replies with its samples' own keys.
    data = [key for key in (f"{prefix}/**", *published) if not key.startswith(ADMIN_SPACE)]
    histories = [f"{key}/{HISTORY}" for key in data]
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [
            # ``**`` does not reach a verbatim chunk (``@ros2_lv``): those published are named.
            {"id": "observe", "permission": "allow", "flows": ["ingress"],
             "messages": ["declare_subscriber", "declare_liveliness_subscriber",
                          "liveliness_query"],
             "key_exprs": ["**", f"{ADMIN_SPACE}/**", f"{prefix}/{LIVE}/**", *published,
                           *histories]},
            {"id": "publications", "permission": "allow", "flows": ["egress"],
             "messages": ["put", "liveliness_token"],
             "key_exprs": [f"{prefix}/**", f"{prefix}/{LIVE}/**", *published, *histories]},
            {"id": "history", "permission": "allow", "flows": ["ingress"],
             "messages": ["query"], "key_exprs": histories},
            {"id": "caches", "permission": "allow", "flows": ["egress"],
             "messages": ["declare_queryable"], "key_exprs": histories},
            {"id": "history-replies", "permission": "allow", "flows": ["egress"],
             "messages": ["reply"], "key_exprs": [*data, *histories]},
            {"id": "commands", "permission": "allow", "flows": ["ingress"],
             "messages": ["query"], "key_exprs": commands},
            {"id": "replies", "permission": "allow", "flows": ["egress"],
             "messages": ["reply", "declare_queryable"], "key_exprs": commands},
            *([{"id": "inputs", "permission": "allow", "flows": ["ingress"],
                "messages": ["put"], "key_exprs": list(inputs)},
               {"id": "input-subscribers", "permission": "allow", "flows": ["egress"],
                "messages": ["declare_subscriber"], "key_exprs": list(inputs)}]
              if inputs else []),
        ],
        "subjects": [{"id": "users", "usernames": list(users)},
                     {"id": "commanders", "usernames": list(commanders)}],
        "policies": [{"rules": ["observe", "publications", "history", "caches",
                                "history-replies"],
                      "subjects": ["users"]},
                     {"rules": ["commands", "replies",
                                *(["inputs", "input-subscribers"] if inputs else [])],
                      "subjects": ["commanders"]}],
    }


def router_access_control(users: list[str], operators: tuple[str, ...],
                          routers: tuple[str, ...] = ()) -> dict[str, Any]:
    """Zenoh's ACL for a router that logs in to the daemon as one of ``routers`` and
    serves clients who log in to it with the daemon's users file.

    The router's link to the daemon is one it opened, so the daemon is not logged in on
    the router's side and no subject can name it: this ACL allows by default and denies
    what each logged-in user must not do, on ``**`` and ROS 2's graph (a deny rule catches
    only the key expressions it includes): no user publishes, deletes, declares a
    queryable or a liveliness token (no one can pose as the daemon, nor as its ROS 2
    node, nor answer for its transient_local topics' history), and only the operators (everyone
    when there are none) query. The daemon's own ACL and its refusal of any query that is
    not exactly one command key do the rest. A user of the router's dictionary that is
    not in ``users`` would not be held by these rules."""
    observers = [u for u in users if u not in operators and u not in routers]
    rules: list[dict[str, Any]] = [
        # ``**`` does not reach a verbatim chunk: ROS 2's graph (``@ros2_lv``, where the
        # daemon's node is declared with [ros2]) and the advanced publishers' histories
        # (``<key>/@adv``: a cache of one's own would answer a transient_local
        # subscriber) are named.
        {"id": "no-publishing", "permission": "deny", "flows": ["ingress"],
         "messages": ["put", "delete", "declare_queryable", "liveliness_token"],
         "key_exprs": ["**", f"{ADMIN_SPACE}/**", "**/@adv/**"]}]
    subjects: list[dict[str, Any]] = [{"id": "users", "usernames": list(users)}]
    policies: list[dict[str, Any]] = [{"rules": ["no-publishing"], "subjects": ["users"]}]
    if operators and observers:
        rules.append({"id": "no-commands", "permission": "deny", "flows": ["ingress"],
                      "messages": ["query"], "key_exprs": ["**"]})
        subjects.append({"id": "observers", "usernames": observers})
        policies.append({"rules": ["no-commands"], "subjects": ["observers"]})
    return {"enabled": True, "default_permission": "allow", "rules": rules,
            "subjects": subjects, "policies": policies}
