"""The TRC/PMAC driver against the PMAC simulator on a real pseudo-terminal, in the
built-in dialect and in a lab's altered one (tests/conftest.py, DIALECT_CHANGES: the kill
and the jog speed renamed, another error reply), which the simulator is given too: every
test that opens the driver on the simulator runs in both."""

from __future__ import annotations

import os
import re
import time

import pytest

from headd.drivers import pmac
from headd.drivers.dialect import builtin_dialect
from headd.drivers.errors import (
    FaultError,
    HeadError,
    HeadTimeoutError,
    ImplausibleStateError,
    LimitError,
    NotAvailableError,
    NotConfiguredError,
    ProtocolError,
    RefusedQueryError,
    StaleReplyError,
    is_link_error,
)
from headd.drivers.model import KIEL
from headd.drivers.pmac import (
    JOG_ACCEL,
    JOG_SPEED,
    TYPE,
    VERSION,
    Home,
    Identify,
    JogBy,
    JogStop,
    JogTo,
    PmacDialect,
    Query,
    Reset,
)
from headd.drivers.trc import TrcController
from headd.sim.faults import answer_fault_line
from headd.sim.pmac_server import CONTROLLER_TYPE, CONTROLLER_VERSION, PmacServer
from tests.conftest import altered_dialect


@pytest.fixture(params=["built-in", "altered"])
def dialect(request) -> PmacDialect:
    """Both dialects, for the simulator (conftest's pmac_server) and the driver (trc)."""
    return builtin_dialect() if request.param == "built-in" else altered_dialect()


def wire(dialect: PmacDialect, *commands: pmac.Command) -> bytes:
    """The command line of ``commands``, as it reaches the controller (without its end)."""
    return dialect.format_line(commands).encode("ascii")


def test_identification_at_open(trc: TrcController):
    assert trc.info is not None
    assert trc.info.model == CONTROLLER_TYPE
    assert trc.info.version == CONTROLLER_VERSION
    assert trc.info.backend == "trc"


def test_homing_from_power_on_offsets(trc: TrcController, sim_head):
    states = trc.read_state()
    assert not any(s.homed for s in states.values())
    assert all(s.position_deg == 0.0 for s in states.values())   # incremental encoders
    trc.activate()
    with pytest.raises(NotConfiguredError, match="not homed"):
        trc.move({"pan": 1.0})
    trc.home()
    states = trc.wait_homed(timeout_s=10.0)
    assert all(s.homed and s.in_position for s in states.values())
    for name, state in states.items():
        assert state.position_deg == pytest.approx(0.0, abs=KIEL.axes[name].resolution_deg)
        assert sim_head.by_name[name].actual == 0.0      # on the switch, for real


def test_multi_axis_move_is_one_line(homed_trc: TrcController, pmac_server: PmacServer,
                                     dialect: PmacDialect):
    before = pmac_server.line_count
    homed_trc.move({"pan": 10.0, "tilt": -5.0, "left_vergence": 4.0, "right_vergence": 3.0})
    assert pmac_server.line_count == before + 1
    line = pmac_server.lines[-1]
    commands = dialect.parse_line(line)
    assert [type(c) for c in commands] == [JogTo] * 4
    assert line.startswith(wire(dialect, JogTo(1, 2000), JogTo(2, -1000)))
    states = homed_trc.wait_in_position(timeout_s=5.0)
    assert states["pan"].position_deg == pytest.approx(10.0)
    assert states["tilt"].position_deg == pytest.approx(-5.0)
    assert states["left_vergence"].position_deg == pytest.approx(4.0, abs=0.006)
    assert states["right_vergence"].position_deg == pytest.approx(3.0, abs=0.006)


def test_state_read_is_one_line_per_read(trc: TrcController, pmac_server: PmacServer,
                                         dialect: PmacDialect):
    before = pmac_server.line_count
    for _ in range(5):
        trc.read_state()
    assert pmac_server.line_count == before + 5
    assert set(list(pmac_server.lines)[-5:]) == {dialect.state_query([1, 2, 3, 4])[0].encode()}


def spy_hex(data: bytes) -> str:
    """The first 16 bytes as pyserial's spy:// dump shows them in a row (an extra space
    after the eighth)."""
    row = [f"{b:02X}" for b in data[:16]]
    return " ".join(row[:8]) + ("  " + " ".join(row[8:]) if len(row) > 8 else "")


def test_state_read_seen_in_a_spy_dump(pmac_server: PmacServer, tmp_path,
                                       dialect: PmacDialect):
    dump = tmp_path / "traffic.txt"
    ctl = TrcController(KIEL, port=f"spy://{pmac_server.path}?file={dump}", timeout_s=0.3,
                        dialect=dialect)
    ctl.open()
    for _ in range(3):
        ctl.read_state()
    ctl.close()
    text = dump.read_text(errors="replace")
    # spy's hex dump: each write starts a "TX   0000" row (longer writes continue on
    # 0010, 0020, ...). One write for TYPE VERSION, one per state read: open reads once,
    # close once (to stop any axis still moving).
    writes = [line for line in text.splitlines() if " TX   0000 " in line]
    assert len(writes) == 1 + 1 + 3 + 1
    assert sum(spy_hex(dialect.state_query([1, 2, 3, 4])[0].encode()) in w for w in writes) == 5


def test_soft_limits_refuse_before_anything_is_sent(homed_trc: TrcController,
                                                    pmac_server: PmacServer):
    before = pmac_server.line_count
    with pytest.raises(LimitError, match=re.escape("pan 95 deg is outside its soft limits "
                                                   "[-90, 90] deg")):
        homed_trc.move({"pan": 95.0})
    with pytest.raises(LimitError):    # one bad target refuses the whole move
        homed_trc.move({"tilt": 1.0, "left_vergence": 46.0})
    with pytest.raises(LimitError, match="not a finite number"):
        homed_trc.move({"pan": float("nan")})
    with pytest.raises(LimitError, match="not a number"):
        homed_trc.move({"pan": "10"})  # type: ignore[dict-item]
    with pytest.raises(NotConfiguredError, match="unknown axis"):
        homed_trc.move({"roll": 1.0})
    with pytest.raises(LimitError):
        homed_trc.move_relative({"tilt": 50.0})
    with pytest.raises(LimitError):
        homed_trc.set_speed({"pan": 1000.0})
    assert pmac_server.line_count == before
    assert homed_trc.read_state()["tilt"].position_deg == pytest.approx(0.0)


def test_motion_requires_activation(trc: TrcController, pmac_server: PmacServer):
    before = pmac_server.line_count
    with pytest.raises(NotConfiguredError, match="not activated"):
        trc.move({"pan": 1.0})
    assert pmac_server.line_count == before


def test_relative_moves_accumulate_and_go_out_as_checked_absolute_targets(
        homed_trc: TrcController, pmac_server: PmacServer, dialect: PmacDialect):
    homed_trc.move_relative({"pan": 2.0})
    homed_trc.move_relative({"pan": 2.0})
    assert pmac_server.lines[-1] == wire(dialect, JogTo(1, 800))
    assert homed_trc.wait_in_position(["pan"])["pan"].position_deg == pytest.approx(4.0)


def test_relative_move_after_a_stop_cannot_pass_the_soft_limit(homed_trc: TrcController,
                                                               sim_head):
    """A stop leaves the axis short of its target: a relative move counts from where it
    is, and is refused if that lands beyond the limit (found in review)."""
    homed_trc.move({"left_vergence": 40.0})
    time.sleep(0.05)
    homed_trc.stop(["left_vergence"])
    where = homed_trc.wait_in_position(["left_vergence"])["left_vergence"].position_deg
    assert 0.5 < where < 39.0
    with pytest.raises(LimitError):
        homed_trc.move_relative({"left_vergence": 45.5 - where})
    homed_trc.move_relative({"left_vergence": 44.9 - where})
    state = homed_trc.wait_in_position(["left_vergence"])["left_vergence"]
    assert state.position_deg == pytest.approx(44.9, abs=0.01) and state.limit is None
    assert sim_head.by_name["left_vergence"].actual * 0.006 <= 45.0


def test_a_move_onto_a_limit_switch_is_a_fault(homed_trc: TrcController, sim_head):
    # The simulated mechanics' switch sits 2 deg beyond the soft limit: a stuck-open
    # reference (here: the encoder offset) drives the axis onto it.
    sim_head.by_name["tilt"].offset = 5.0 * 200        # the axis is 5 deg off its reference
    homed_trc.move({"tilt": 44.0})
    with pytest.raises(FaultError, match="limit switch"):
        homed_trc.wait_in_position(["tilt"])


def read_rate(ctl: TrcController, motor: int, what: str) -> float:
    """A motor's jog speed or acceleration, asked of the controller."""
    return float(ctl.transact(ctl.dialect.format(Query(motor, what)), answers=1)[0])


def test_rates_keep_their_digits_on_the_wire(trc: TrcController, dialect: PmacDialect):
    from headd.drivers.model import HUMANOID
    ctl = TrcController(HUMANOID, port=trc.port, timeout_s=0.3, dialect=dialect)
    trc.close()
    ctl.open()
    try:
        ctl.set_acceleration({"pan": 1.0})
        assert read_rate(ctl, 1, JOG_ACCEL) == pytest.approx((1 / 0.18) / 1e6)
        ctl.set_speed({"pan": 0.7})            # 0.00388... counts/ms
        assert read_rate(ctl, 1, JOG_SPEED) == pytest.approx(0.7 / 0.18 / 1e3)
    finally:
        ctl.close()


def test_rehoming_is_not_a_reset(homed_trc: TrcController):
    homed_trc.home(["pan"])
    homed_trc.wait_homed(["pan"], timeout_s=10.0)
    assert homed_trc.resets_detected == 0


def test_reconnect_stops_axes_that_kept_moving(homed_trc: TrcController,
                                               pmac_server: PmacServer, sim_head):
    homed_trc.move({"pan": 85.0})
    time.sleep(0.1)
    pmac_server.disconnect()
    pmac_server.reconnect()
    homed_trc.reconnect()
    time.sleep(0.3)
    a = homed_trc.read_state()["pan"]
    assert a.in_position and a.position_deg < 60.0


def test_speed_and_acceleration_set_the_i_variables(homed_trc: TrcController):
    homed_trc.set_speed({"pan": 45.0})
    homed_trc.set_acceleration({"pan": 180.0})
    assert read_rate(homed_trc, 1, JOG_SPEED) == pytest.approx(45.0 * 200 / 1e3)
    assert read_rate(homed_trc, 1, JOG_ACCEL) == pytest.approx(180.0 * 200 / 1e6)
    t0 = time.monotonic()
    homed_trc.move({"pan": 9.0})
    homed_trc.wait_in_position(["pan"])
    assert time.monotonic() - t0 >= 9.0 / 45.0     # the slower speed is really used


@pytest.mark.parametrize("line,error,cls", [
    ("#1FOO", pmac.UNKNOWN_COMMAND, ProtocolError),
    ("#1J=", pmac.UNKNOWN_COMMAND, ProtocolError),
    ("#1J={5}", pmac.ILLEGAL_CHARACTER, ProtocolError),
    ("#5J=100", pmac.NOT_ACTIVATED, NotConfiguredError),
])
def test_error_codes_map_to_the_hierarchy(trc: TrcController, dialect: PmacDialect, line,
                                          error, cls):
    code = dialect.code(error)
    with pytest.raises(cls) as err:
        trc.transact(line)
    assert err.value.code == code
    assert err.value.raw == dialect.error_reply(code)
    assert f"ERR{code:03d}" in str(err.value)
    trc.read_state()          # the link is still good


def test_home_while_moving_is_err011(homed_trc: TrcController, dialect: PmacDialect):
    homed_trc.move({"pan": 60.0})
    with pytest.raises(FaultError) as err:
        homed_trc.home(["pan"])
    assert err.value.code == dialect.code(pmac.MOVE_NOT_FINISHED) and err.value.axis == "pan"
    homed_trc.stop(["pan"])


def test_move_after_kill_is_err012_and_stop_recovers(homed_trc: TrcController,
                                                    dialect: PmacDialect):
    homed_trc.kill(["tilt"])
    assert not homed_trc.read_state()["tilt"].enabled
    with pytest.raises(FaultError) as err:
        homed_trc.move({"tilt": 5.0})
    assert err.value.code == dialect.code(pmac.OPEN_LOOP) and err.value.axis == "tilt"
    homed_trc.stop(["tilt"])
    homed_trc.move({"tilt": 5.0})
    assert homed_trc.wait_in_position(["tilt"])["tilt"].position_deg == pytest.approx(5.0)


def test_stop_decelerates_and_holds_short_of_the_target(homed_trc: TrcController):
    homed_trc.move({"pan": 80.0})
    time.sleep(0.3)
    homed_trc.stop(["pan"])
    state = homed_trc.wait_in_position(["pan"])["pan"]
    assert 2.0 < state.position_deg < 60.0


def test_dropped_reply_times_out_without_hanging(trc: TrcController, pmac_server: PmacServer):
    pmac_server.faults.drop_next = 2          # the request and its one retry
    t0 = time.monotonic()
    with pytest.raises(HeadTimeoutError, match="no complete reply"):
        trc.read_state()
    assert time.monotonic() - t0 < 2 * trc.timeout_s + 0.5
    assert trc.read_state()["pan"].position_deg == 0.0


def test_one_dropped_reply_is_retried(trc: TrcController, pmac_server: PmacServer):
    pmac_server.faults.drop_next = 1
    failed = trc.failed_transactions
    trc.read_state()
    assert trc.failed_transactions == failed + 1
    assert pmac_server.faults.injected["dropped"] == 1


def test_corrupted_and_truncated_replies_are_caught_and_retried(trc: TrcController,
                                                                pmac_server: PmacServer):
    pmac_server.faults.corrupt_next = 1
    trc.read_state()
    pmac_server.faults.truncate_next = 1
    trc.read_state()
    assert trc.failed_transactions == 2
    pmac_server.faults.corrupt_next = 2
    with pytest.raises(ProtocolError, match="non-ASCII"):
        trc.read_state()
    assert trc.read_state()


def test_garbage_from_the_line_is_flushed(trc: TrcController, pmac_server: PmacServer):
    pmac_server.inject(b"\x00\xff garbage \x06\r")
    time.sleep(0.05)
    assert len(trc.read_state()) == 4
    assert trc.failed_transactions == 0


def test_partial_bytes_into_the_controller_are_cleared(trc: TrcController,
                                                       pmac_server: PmacServer,
                                                       dialect: PmacDialect):
    # Noise reaches the controller's input: it holds a partial, illegal command.
    fd = os.open(pmac_server.path, os.O_WRONLY | os.O_NOCTTY)
    os.write(fd, b"\xfe#1")
    os.close(fd)
    time.sleep(0.05)
    assert len(trc.read_state()) == 4        # ERR004 once, CTRL-X, then the retry answers
    assert trc.failed_transactions == 1
    assert dialect.clear not in b"".join(pmac_server.lines)


def test_reset_is_noticed_and_rehoming_recovers(homed_trc: TrcController, sim_head):
    homed_trc.move({"pan": 5.0})
    homed_trc.wait_in_position(["pan"])
    homed_trc.reset_controller()                    # $$$
    states = homed_trc.read_state()
    assert homed_trc.resets_detected == 1
    assert not any(s.homed for s in states.values())
    assert homed_trc.needs_homing == list(KIEL.axes)
    with pytest.raises(NotConfiguredError, match="not homed"):
        homed_trc.move({"pan": 6.0})
    homed_trc.home()
    homed_trc.wait_homed(timeout_s=10.0)
    homed_trc.move({"pan": 6.0})
    assert homed_trc.wait_in_position(["pan"])["pan"].position_deg == pytest.approx(6.0)
    assert sim_head.by_name["pan"].actual == pytest.approx(6.0 * 200)


def test_unsolicited_reset_with_banner_is_noticed(homed_trc: TrcController,
                                                  pmac_server: PmacServer):
    pmac_server.trigger_reset(banner=True)
    time.sleep(0.05)
    states = homed_trc.read_state()
    assert not states["pan"].homed and homed_trc.resets_detected == 1


def test_port_disappearing_and_coming_back(homed_trc: TrcController, pmac_server: PmacServer):
    pmac_server.disconnect()
    t0 = time.monotonic()
    with pytest.raises(NotAvailableError, match="serial link .* lost"):
        homed_trc.read_state()
    assert time.monotonic() - t0 < 1.0
    pmac_server.reconnect()               # a new pty behind the same link path
    info = homed_trc.reconnect()
    assert info.model == CONTROLLER_TYPE
    assert homed_trc.read_state()["pan"].homed     # the controller itself kept its homing


def test_close_is_safe_twice_and_after_the_link_is_gone(homed_trc: TrcController,
                                                        pmac_server: PmacServer):
    pmac_server.disconnect()
    homed_trc.close()
    homed_trc.close()
    assert not homed_trc.is_open


def test_silent_controller_times_out_at_open(silent_pty: str):
    ctl = TrcController(KIEL, port=silent_pty, timeout_s=0.2, retries=0)
    t0 = time.monotonic()
    with pytest.raises(HeadTimeoutError, match="no controller answered"):
        ctl.open()
    assert time.monotonic() - t0 < 1.0
    assert not ctl.is_open


def test_missing_port_is_not_available(tmp_path):
    ctl = TrcController(KIEL, port=str(tmp_path / "ttyNONE"), timeout_s=0.2)
    with pytest.raises(NotAvailableError, match="cannot open serial port"):
        ctl.open()


# ---- a controller that misbehaves: refuses everything, lags, reports nonsense ----------
def _fault(server: PmacServer, line: str) -> None:
    assert answer_fault_line(server, line)["ok"]


@pytest.mark.parametrize("code", [3, 11, 12, 13, 999])
def test_a_refused_state_query_is_never_the_controllers_say(trc: TrcController,
                                                            pmac_server: PmacServer, code):
    _fault(pmac_server, f"err {code}")
    with pytest.raises(RefusedQueryError) as err:
        trc.read_state()
    assert err.value.code == code and err.value.refusal.startswith(f"ERR{code:03d} ")
    assert is_link_error(err.value)
    with pytest.raises(RefusedQueryError):
        trc.verify()
    with pytest.raises(HeadError) as refused:      # a command refused: its say, as before
        trc.kill(["pan"])
    assert refused.value.code == code and not is_link_error(refused.value)
    _fault(pmac_server, "none")
    trc.verify()
    assert len(trc.read_state()) == 4


def test_a_reply_one_exchange_late_is_caught_and_never_sent_again(homed_trc: TrcController,
                                                                  pmac_server: PmacServer,
                                                                  dialect: PmacDialect):
    _fault(pmac_server, "stale")
    before = pmac_server.line_count
    with pytest.raises(StaleReplyError, match="12 answers, expected 0") as err:
        homed_trc.move({"pan": 5.0})         # it gets the last state read's reply
    assert is_link_error(err.value)
    assert pmac_server.line_count == before + 1    # once: a copy would get the first's reply
    with pytest.raises(StaleReplyError, match="0 answers, expected 12"):
        homed_trc.read_state()               # the move's reply
    homed_trc.read_state()                   # a state read after a state read passes...
    for query in (TYPE, VERSION, TYPE):          # ...the link check, in turn, never
        with pytest.raises(StaleReplyError, match="a reply to another request"):
            homed_trc.verify()
        assert pmac_server.lines[-1] == wire(dialect, Identify(query))
    _fault(pmac_server, "none")
    homed_trc.verify()
    homed_trc.verify()
    assert homed_trc.wait_in_position(["pan"])["pan"].position_deg == pytest.approx(5.0)


def test_each_answer_must_have_the_form_its_request_asks_for(trc: TrcController,
                                                            pmac_server: PmacServer,
                                                            dialect: PmacDialect):
    trc.transact(dialect.format(Identify(TYPE)), forms=(pmac.TEXT,))
    _fault(pmac_server, "stale")
    with pytest.raises(StaleReplyError, match=r"answer 1 'PMAC1 .*' is not a number"):
        trc.transact(dialect.format(Query(1, JOG_SPEED)), forms=(pmac.NUMBER,))
    with pytest.raises(StaleReplyError, match=r"answer 1 '\d+(\.\d+)?' is not a text"):
        trc.transact(dialect.format(Identify(VERSION)), forms=(pmac.TEXT,))   # the speed


def test_the_link_check_is_one_short_query(trc: TrcController, pmac_server: PmacServer,
                                           dialect: PmacDialect):
    before = pmac_server.bytes_in
    trc.verify()
    trc.verify()
    sent = [wire(dialect, Identify(what)) + dialect.line_end for what in (TYPE, VERSION)]
    assert pmac_server.bytes_in - before == sum(len(line) for line in sent)


def test_impossible_positions_are_refused_and_never_kept(homed_trc: TrcController,
                                                         pmac_server: PmacServer):
    good, read_at = homed_trc.read_state(), homed_trc.last_read_s
    _fault(pmac_server, "beyond")
    with pytest.raises(ImplausibleStateError,
                       match=r"pan reads 4999\.995 deg, more than motion\.position_margin_deg "
                             r"= 5 deg beyond its soft limits \[-90, 90\]") as err:
        homed_trc.read_state()
    assert is_link_error(err.value)
    assert homed_trc.last_state == good and homed_trc.last_read_s == read_at
    _fault(pmac_server, "none")
    assert homed_trc.read_state()["pan"].position_deg == pytest.approx(0.0, abs=0.01)


def test_a_read_of_positions_alone_asks_for_nothing_else(homed_trc: TrcController,
                                                          pmac_server: PmacServer,
                                                          dialect: PmacDialect):
    """``read_positions``: one line with the position query of each axis asked (``#3P``),
    the angle the full read gives, and ``last_state`` left as the full read was."""
    homed_trc.move({"left_vergence": 4.0})
    homed_trc.wait_in_position(["left_vergence"], timeout_s=5.0)
    full = homed_trc.read_axes(["left_vergence"])
    before = pmac_server.line_count
    got = homed_trc.read_positions(["left_vergence"])
    assert lines_since(pmac_server, before) == [
        dialect.state_query([3], pmac.POSITION_ONLY)[0].encode()]
    assert got == {"left_vergence": full["left_vergence"].position_deg}
    assert homed_trc.last_state["left_vergence"] == full["left_vergence"]


def test_an_impossible_position_read_alone_is_refused(homed_trc: TrcController,
                                                      pmac_server: PmacServer):
    """A position beyond the travel, read alone, is refused as the full read refuses it."""
    homed_trc.read_state()
    _fault(pmac_server, "beyond")
    with pytest.raises(ImplausibleStateError, match=r"left_vergence reads 5999\.99"):
        homed_trc.read_positions(["left_vergence"])
    _fault(pmac_server, "none")


def lines_since(server: PmacServer, count: int) -> list[bytes]:
    """What reached the simulated controller after its first ``count`` lines."""
    return list(server.lines)[count - server.line_count:] if server.line_count > count else []


def test_home_and_reset_are_never_sent_twice(homed_trc: TrcController,
                                             pmac_server: PmacServer, dialect: PmacDialect):
    """A lost reply to HM or $$$ is not retried: the controller took the first (a second
    HM restarts or refuses the homing, a second $$$ resets it again)."""
    homed_trc.move({"pan": 2.0})
    homed_trc.wait_in_position(["pan"])
    pmac_server.faults.drop_next = 1
    count = pmac_server.line_count
    home = wire(dialect, Home(1))
    with pytest.raises(HeadTimeoutError,
                       match=re.escape(f"no complete reply to {home.decode()!r}")):
        homed_trc.home(["pan"])
    assert lines_since(pmac_server, count) == [home]
    assert homed_trc.wait_homed(["pan"], timeout_s=5.0)["pan"].position_deg == 0.0
    pmac_server.faults.drop_next = 1
    count = pmac_server.line_count
    reset = wire(dialect, Reset())
    with pytest.raises(HeadTimeoutError,
                       match=re.escape(f"no complete reply to {reset.decode()!r}")):
        homed_trc.reset_controller()
    assert lines_since(pmac_server, count) == [reset]
    assert pmac_server.head.resets == 1


def test_an_open_loop_axis_with_its_amplifier_on_is_not_enabled(homed_trc: TrcController,
                                                                pmac_server: PmacServer,
                                                                sim_head, dialect: PmacDialect):
    """The loop opened with the amplifier still on (the PMAC's open-loop output command):
    not enabled, so a wait fails at once and close leaves it as it is (a stop would close
    its loop)."""
    tilt = sim_head.by_name["tilt"]
    with sim_head.lock:
        sim_head.update()
        tilt.open_loop = True
    assert dialect.decode_status(dialect.encode_status(tilt.status())).amplifier_enabled
    state = homed_trc.read_state()["tilt"]
    assert not state.enabled and not state.in_position
    with pytest.raises(FaultError, match="move of tilt failed: amplifier off"):
        homed_trc.wait_in_position(["tilt"], timeout_s=1.0)
    count = pmac_server.line_count
    homed_trc.close()
    jogs = [c for line in lines_since(pmac_server, count) for c in dialect.parse_line(line)
            if isinstance(c, (JogTo, JogBy, JogStop))]
    assert jogs == []
    assert tilt.open_loop and tilt.amp_enabled


class AnswersThenRefuses(PmacServer):
    """The simulated controller, answering the four-axis state read as a controller that
    stops at a command it refuses mid-line: motor 1's three answers, then ``refusal``
    (an error reply), or the answers in the order of the older line (each query kind for
    every motor in turn: ``by_kind``)."""

    refusal: bytes | None = None
    by_kind = False

    def execute(self, line: bytes) -> bytes:
        reply = super().execute(line)
        if line != self.dialect.state_query([1, 2, 3, 4])[0].encode():
            return reply
        answers, _ = self.dialect.parse_reply(reply)
        if self.refusal is not None:
            return self.dialect.reply(answers[:3])[:-1] + self.refusal
        if self.by_kind:
            return self.dialect.reply(answers[0::3] + answers[1::3] + answers[2::3])
        return reply


@pytest.mark.parametrize("fault", ["refusal", "by_kind"])
def test_a_state_read_refused_mid_line_or_answered_out_of_order_places_nothing(
        sim_head, tmp_path, dialect: PmacDialect, fault):
    """The state read's answers are placed by the queries asked: motor 1's answers before
    a refusal for motor 2 are no state of motor 1's (the read is refused, as a whole), and
    answers in another order than asked do not fit (each answer's form is checked at its
    place); either way nothing of that read is kept."""
    server = AnswersThenRefuses(sim_head, baudrate=115200, link_path=str(tmp_path / "tty"),
                                dialect=dialect)
    server.start()
    ctl = TrcController(KIEL, port=server.port, baudrate=115200, timeout_s=0.3,
                        dialect=dialect)
    try:
        ctl.open()
        kept = ctl.read_state()
        read_s = ctl.last_read_s
        if fault == "refusal":
            server.refusal = dialect.error_reply(3)
            with pytest.raises(RefusedQueryError) as err:
                ctl.read_state()
            assert err.value.code == 3
        else:
            server.by_kind = True
            with pytest.raises(StaleReplyError, match="answer 3 .* is not a status"):
                ctl.read_state()
        assert ctl.last_state == kept and ctl.last_read_s == read_s
        server.refusal, server.by_kind = None, False
        assert set(ctl.read_state()) == set(kept)
    finally:
        ctl.close()
        server.stop()
