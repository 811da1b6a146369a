"""motion.dialect: the TRC controller's dialect file, read and checked with the config, and
given to the driver (docs/dialect.md)."""

from __future__ import annotations

import pytest

from headd.backends import make_motion
from headd.config import ConfigError, parse_config
from headd.config.files import read_dialect
from headd.drivers.pmac import Kill
from tests.drivers.test_dialect import changed


def test_a_configs_bad_dialect_is_refused_with_the_config_naming_both_files(tmp_path,
                                                                           monkeypatch):
    # A relative path (read from the working directory): a value over 80 characters
    # would be shown cut.
    monkeypatch.chdir(tmp_path)
    lab = "lab.toml"
    (tmp_path / lab).write_text(changed(('kill = "K"', 'kill = "HM"')), encoding="utf-8")
    with pytest.raises(ConfigError) as refused:
        parse_config({"motion": {"backend": "trc", "port": "/dev/ttyS0",
                                 "dialect": lab}}, source="head.toml")
    assert refused.value.key == "motion.dialect"
    assert str(refused.value).startswith(f'head.toml: motion.dialect = "{lab}": {lab}: '
                                         "commands.kill: ambiguous")
    with pytest.raises(ConfigError, match=r"cannot read motion.dialect .*none\.toml: No such "):
        parse_config({"motion": {"dialect": str(tmp_path / "none.toml")}}, source="head.toml")
    with pytest.raises(ConfigError, match="it is a directory"):
        read_dialect(str(tmp_path), "--dialect")
    # Nested past Python's recursion limit: one line, not a RecursionError.
    (tmp_path / "deep.toml").write_text("x = " + "[" * 100000 + "]" * 100000 + "\n",
                                        encoding="utf-8")
    with pytest.raises(ConfigError, match=r"motion.dialect = \"deep.toml\": deep.toml: not a "
                       "dialect: its arrays or tables are nested too deeply"):
        parse_config({"motion": {"dialect": "deep.toml"}}, source="head.toml")


def test_a_configs_good_dialect_reaches_the_driver(tmp_path):
    lab = tmp_path / "lab.toml"
    lab.write_text(changed(('kill = "K"', 'kill = "OFF"')), encoding="utf-8")
    config = parse_config({"motion": {"backend": "trc", "port": "/dev/ttyS0",
                                      "dialect": str(lab)}}, source="head.toml")
    motion = make_motion(config)            # constructed, not opened
    assert motion.dialect.source == str(lab) and motion.dialect.format(Kill(1)) == "#1OFF"
    assert make_motion(parse_config({"motion": {"backend": "trc", "port": "/dev/ttyS0"}})
                       ).dialect.format(Kill(1)) == "#1K"
