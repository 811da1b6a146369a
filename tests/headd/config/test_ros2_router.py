"""[ros2] router (issue 31, item 7): an endpoint, another than the daemon's own, and not
with logins (the daemon's access control cannot name a router it connects to)."""

from __future__ import annotations

import pytest

from headd.config import ConfigError, parse_config
from headd.config.parse import with_endpoints
from headd.ros2.daemon import connect_endpoints

ROUTER = "tcp/localhost:7447"


def ros2(**keys) -> dict:
    return {"enabled": True, **keys}


def test_the_router_is_connected_to_beside_zenoh_connect():
    config = parse_config({"zenoh": {"listen": ["tcp/127.0.0.1:7448"],
                                     "connect": ["tcp/10.0.0.5:7447"]},
                           "ros2": ros2(router=ROUTER)})
    assert config.ros2.router == ROUTER
    assert connect_endpoints(config.zenoh.connect, config.ros2) == ("tcp/10.0.0.5:7447", ROUTER)
    # None by default, and none with [ros2] off.
    assert parse_config({"ros2": ros2()}).ros2.router == ""
    off = parse_config({"zenoh": {"listen": ["tcp/127.0.0.1:7448"]},
                        "ros2": {"enabled": False, "router": ROUTER}})
    assert connect_endpoints((), off.ros2) == ()


@pytest.mark.parametrize("data, words", [
    ({"ros2": ros2(router="localhost:7447")}, ["ros2.router", "no PROTOCOL/ in front"]),
    ({"ros2": ros2(router="tcp/localhost:99999")}, ["ros2.router", "not in 1-65535"]),
    # The built-in listen is rmw_zenohd's port: the daemon would connect to itself.
    ({"ros2": ros2(router=ROUTER)},
     ["ros2.router = \"tcp/localhost:7447\" is where the daemon itself listens",
      "zenoh.listen tcp/127.0.0.1:7447", "tcp/127.0.0.1:7448"]),
    ({"zenoh": {"listen": ["tcp/0.0.0.0:7447"]}, "ros2": ros2(router="tcp/127.0.0.1:7447")},
     ["is where the daemon itself listens"]),
])
def test_a_bad_router_is_refused_in_one_line(data, words):
    with pytest.raises(ConfigError) as err:
        parse_config(data, source="head.toml")
    assert err.value.key == "ros2.router"
    text = str(err.value)
    assert "\n" not in text and text.startswith("head.toml: ")
    for word in words:
        assert word in text


def test_a_router_with_logins_is_refused(tmp_path):
    users = tmp_path / "users.txt"
    users.write_text("ops:secret\n")
    with pytest.raises(ConfigError, match="ros2.router .* with zenoh.users_file") as err:
        parse_config({"zenoh": {"listen": ["tcp/127.0.0.1:7448"], "users_file": str(users)},
                      "ros2": ros2(router=ROUTER)})
    assert err.value.key == "ros2.router"


def test_listen_given_on_the_command_line_is_checked_against_the_router():
    config = parse_config({"zenoh": {"listen": ["tcp/127.0.0.1:7448"]},
                           "ros2": ros2(router=ROUTER)}, source="head.toml")
    with pytest.raises(ConfigError, match="head.toml with --listen: ros2.router"):
        with_endpoints(config, listen=["tcp/127.0.0.1:7447"])
    assert with_endpoints(config, listen=["tcp/127.0.0.1:7449"]).zenoh.listen == (
        "tcp/127.0.0.1:7449",)
