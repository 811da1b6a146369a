"""``headd config check|show|doc|router-acl``."""

from __future__ import annotations

import argparse
import json
from typing import Any

from headd.config import ConfigError, load_config, to_toml


def cmd_config_check(args: argparse.Namespace) -> int:
    from headd.backends import check_assembly

    config = load_config(args.file)
    check_assembly(config)          # its names and calibration file, as headd run checks them
    print(f"{args.file}: ok (head {config.head.name!r}, model {config.head.model}, "
          f"motion backend {config.motion.backend}, cameras {config.cameras.backend})")
    return 0


def cmd_config_show(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    print(f"# effective configuration from {config.source}")
    print(to_toml(config.to_dict()), end="")
    return 0


def cmd_config_doc(args: argparse.Namespace) -> int:
    """The reference of every key as Markdown: docs/config.md."""
    from headd.backends import assembly_names
    from headd.config.doc import config_markdown

    print(config_markdown(assembly_names()), end="")
    return 0


def cmd_config_router_acl(args: argparse.Namespace) -> int:
    """The access_control block of a router that logs in to this daemon (zenoh.routers)."""
    from headd.bus.access import router_access_control
    from headd.config import read_users

    config = load_config(args.config)
    z = config.zenoh
    if not z.users_file:
        raise ConfigError("zenoh.users_file is not set: without logins a router cannot tell "
                          "an operator from anyone else", key="zenoh.users_file",
                          source=config.source)
    acl = router_access_control(read_users(z.users_file), z.operators, z.routers)
    print(json.dumps({"access_control": acl}, indent=2))
    return 0


def add_commands(sub: Any) -> None:
    p = sub.add_parser("config", help="check, show or document a configuration")
    csub = p.add_subparsers(dest="config_command", required=True, metavar="ACTION")
    c = csub.add_parser("check", help="validate a config file")
    c.add_argument("file")
    c.set_defaults(func=cmd_config_check)
    c = csub.add_parser("show", help="print the effective configuration as TOML")
    c.add_argument("--config", help="config file (default: the built-in default)")
    c.set_defaults(func=cmd_config_show)
    c = csub.add_parser("doc", help="print the reference of every key (type, default, "
                        "allowed values, meaning) as Markdown: docs/config.md")
    c.set_defaults(func=cmd_config_doc)
    c = csub.add_parser("router-acl", help="print, as JSON, the access_control block of a "
                        "Zenoh router that connects to this daemon as one of zenoh.routers, "
                        "for the router's own config")
    c.add_argument("--config", required=True, help="the daemon's config file")
    c.set_defaults(func=cmd_config_router_acl)
