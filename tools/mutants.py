"""Mutation check of headd's safety code: each mutant a single plausible change to the code,
applied alone to a copy of the tree, must make its tests fail.

This is how done-when 5 of issue 13 ("a single plausible change to the safety code is
caught by the tests") is checked, and how it is checked again after a change: a mutant
that survives is a hole in the tests (or an equivalent change: say so beside it).

    python tools/mutants.py                 # every mutant, JSON on stdout
    python tools/mutants.py --list          # their names, files and tests
    python tools/mutants.py --only trc-hm-retried --only rate-negative
    python tools/mutants.py --baseline      # first: each selection passes unmutated

Each mutant is (name, file, the exact old text, the new text, the tests that must kill
it); one whose old text is not in its file exactly once is refused before anything runs
(the code moved on: update the mutant). The tree is copied (without .git, .venv, caches)
to a temporary directory for each mutant, the change made there, and its tests run there
with this Python (``python -m pytest`` from the copy's root imports the copy: its
``drivers/`` and ``sim/`` are linked in where pyproject.toml's package-dir installs them,
``headd/drivers`` and ``headd/sim``, or the editable install would import the working
tree's instead, unmutated; this is checked before anything runs). The working tree is
never written. Stdlib only; not run by CI (59 mutants: 3 minutes on two cores, 5.4
with --baseline, measured at a load average of 5).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
_SKIP = shutil.ignore_patterns(".git", ".venv", "__pycache__", ".pytest_cache", "build",
                               "dist", "*.egg-info", "out", "tools")


@dataclass(frozen=True)
class Mutant:
    name: str
    file: str                    # relative to the root
    old: str                     # must occur exactly once in the file
    new: str
    tests: tuple[str, ...]       # pytest node ids (or files) that must fail
    why: str                     # what the change would let through


T_IFACE = "tests/drivers/test_interface.py"
T_TRC = "tests/drivers/test_trc.py"
T_MODBUS = "tests/drivers/test_modbus.py"
T_SIMBACK = "tests/sim/test_backend.py"
T_FAULTS = "tests/headd/daemon/test_faults.py"
T_START = "tests/headd/daemon/test_start.py"
T_BUS = "tests/headd/bus/test_bus.py"
T_ACCESS = "tests/headd/bus/test_access.py"
T_CONFIG = "tests/headd/config/test_config.py"
T_SIGNALS = "tests/headd/daemon/test_signals.py"
T_SIMFAULTS = "tests/sim/test_faults.py"
T_FLOOD = "tests/headd/bus/test_flood.py"
T_JOBS = "tests/headd/daemon/test_jobs.py"
T_MOVE = "tests/headd/daemon/test_move.py"
T_JOG = "tests/headd/test_jog.py"
T_SKEW = "tests/headd/test_skew.py"
T_CALIBRATION_INTERRUPT = "tests/headd/calibration/test_interrupt.py"
T_CALIBRATION_FILE = "tests/headd/calibration/test_file.py"
T_WEB_ACCESS = "tests/headd/web/test_access.py"
T_WEB_BOUNDS = "tests/headd/web/test_bounds.py"


def _t(file: str, *names: str) -> tuple[str, ...]:
    return tuple(f"{file}::{n}" for n in names) if names else (file,)


MUTANTS: list[Mutant] = [
    # ---- the ones the adversarial review found unnoticed (issue 13) ---------------------
    Mutant("rate-negative", "drivers/interface.py",
           "if not 0 < value <= top:", "if not value <= top:",
           _t(T_IFACE, "test_a_rate_that_is_not_positive_is_refused_before_anything_is_sent"),
           "set_speed({'pan': -1000}) sent I122=200: backends take abs()"),
    Mutant("job-failure-no-stop", "headd/daemon/jobs.py",
           "            safe_stop(state.motion)    # never leave the motors moving after a "
           "failure\n", "",
           _t(T_FAULTS, "test_a_single_refused_command_is_the_controllers_say_not_a_fault"),
           "a failed job leaves the axes moving"),
    Mutant("thread-death-no-stop", "headd/daemon/core.py",
           "        if self.motion is not None and self.motion.is_open:\n"
           "            safe_stop(self.motion)\n\n    def _start(",
           "        pass\n\n    def _start(",
           _t(T_FAULTS, "test_a_thread_that_dies_leaves_no_axis_moving"),
           "a thread of the daemon that dies leaves the axes moving"),
    Mutant("stop-moving-and", "drivers/interface.py",
           "s.enabled and (s.velocity_deg_s != 0.0 or not s.in_position)",
           "s.enabled and (s.velocity_deg_s != 0.0 and not s.in_position)",
           _t(T_IFACE, "test_close_and_reconnect_stop_an_axis_that_reads_still_but_is_not_"
              "in_position"),
           "close/reconnect skip an axis at velocity 0 not in position (a move just sent)"),
    Mutant("recovery-no-first-stop", "headd/daemon/recovery.py",
           "        safe_stop(motion)                    # where it can: a silent controller "
           "may listen\n", "",
           _t(T_FAULTS, "test_a_silent_controller_is_told_to_stop_while_it_is_silent"),
           "on a fault nobody tells the axes to stop until the link is back"),
    Mutant("trc-hm-retried", "drivers/trc.py",
           "self.transact(self.dialect.format_line(pmac.Home(a.motor) for a in axes),\n"
           "                      idempotent=False)",
           "self.transact(self.dialect.format_line(pmac.Home(a.motor) for a in axes))",
           _t(T_TRC, "test_home_and_reset_are_never_sent_twice"),
           "HM sent again after a lost reply"),
    Mutant("trc-reset-retried", "drivers/trc.py",
           "self.transact(self.dialect.format(pmac.Reset()), idempotent=False)",
           "self.transact(self.dialect.format(pmac.Reset()))",
           _t(T_TRC, "test_home_and_reset_are_never_sent_twice"),
           "$$$ sent again after a lost reply"),
    Mutant("trc-open-loop-enabled", "drivers/trc.py",
           "enabled=status.amplifier_enabled and not status.open_loop,",
           "enabled=status.amplifier_enabled,",
           _t(T_TRC, "test_an_open_loop_axis_with_its_amplifier_on_is_not_enabled"),
           "an open-loop axis with its amplifier on counts as enabled (and is re-enabled "
           "by the stop of close)"),
    Mutant("sim-open-loop-enabled", "sim/backend.py",
           "enabled=axis.amp_enabled and not axis.open_loop,", "enabled=axis.amp_enabled,",
           _t(T_SIMBACK, "test_an_open_loop_axis_with_its_amplifier_on_is_not_enabled"),
           "the in-process backend: the same"),
    Mutant("daemon-fixate-unhomed", "headd/daemon/commands.py",
           '        require_homed(motion, "fixate")\n        joints = ', "        joints = ",
           _t(T_START, "test_until_homed_commands_are_refused_with_the_reason_and_a_stop_is_"
              "obeyed"),
           "fixate of an unhomed head reaches the driver (which alone refuses it)"),
    Mutant("daemon-explore-unhomed", "headd/daemon/commands.py",
           '        require_homed(self._state.motion, "explore")\n', "",
           _t(T_START, "test_until_homed_commands_are_refused_with_the_reason_and_a_stop_is_"
              "obeyed"),
           "explore of an unhomed head reaches the driver"),
    Mutant("explore-elevation-unchecked", "headd/bus/messages.py",
           "if not (tilt.min_deg <= el[0] and el[1] <= tilt.max_deg):",
           "if not (tilt.min_deg <= el[0]):",
           _t(T_BUS, "test_bad_commands_get_an_error_reply_and_nothing_moves"),
           "explore accepts an elevation above the tilt limits"),
    Mutant("backoff-constant", "headd/daemon/recovery.py",
           "delay = min(2 * delay, self._settings.reconnect_max_s)",
           "delay = min(delay, self._settings.reconnect_max_s)",
           _t(T_FAULTS, "test_reconnect_attempts_back_off_doubling_up_to_the_longest_wait"),
           "reconnect attempts at a constant rate"),
    Mutant("modbus-trigger-unchecked", "drivers/modbus.py",
           "if regs[:trigger] != data[:trigger] or regs[trigger:trigger + 2] != [0, 0]:",
           "if regs[:trigger] != data[:trigger]:",
           _t(T_MODBUS, "test_a_drive_that_keeps_the_data_but_not_the_trigger_is_an_error"),
           "a drive that did not take the trigger passes as moving"),
    Mutant("bool-as-number", "drivers/interface.py",
           "if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, "
           "np.integer)):",
           "if not isinstance(value, (int, float, np.floating, np.integer)):",
           _t(T_IFACE, "test_a_bool_is_not_a_number_of_degrees"),
           "move({'pan': True}) moves pan to 1 deg"),
    Mutant("limit-exact-max-refused", "drivers/model.py",
           "self.min_deg <= deg <= self.max_deg", "self.min_deg <= deg < self.max_deg",
           _t(T_IFACE, "test_a_move_to_exactly_a_soft_limit_is_sent"),
           "a move to exactly the upper soft limit is refused"),
    Mutant("limit-exact-min-refused", "drivers/model.py",
           "self.min_deg <= deg <= self.max_deg", "self.min_deg < deg <= self.max_deg",
           _t(T_IFACE, "test_a_move_to_exactly_a_soft_limit_is_sent"),
           "a move to exactly the lower soft limit is refused"),
    Mutant("config-equal-limits", "headd/config/checks.py",
           "if not spec.min_deg < spec.max_deg:", "if not spec.min_deg <= spec.max_deg:",
           _t(T_CONFIG, "test_invalid_config_names_key_value_and_allowed"),
           "min_deg == max_deg accepted: an axis that cannot move"),
    Mutant("acl-no-operators-denies-all", "headd/bus/access.py",
           "if u in operators or u in routers] if operators else users",
           "if u in operators or u in routers] if operators else []",
           _t(T_ACCESS, "test_with_no_operators_every_user_may_command"),
           "users_file without operators: no one may command (the rule: every user may)"),
    Mutant("acl-no-operators-no-commands", "headd/bus/access.py",
           '{"rules": ["commands", "replies"], "subjects": ["commanders"]}]',
           '*([{"rules": ["commands", "replies"], "subjects": ["commanders"]}] '
           'if operators else [])]',
           _t(T_ACCESS, "test_with_no_operators_every_user_may_command"),
           "users_file without operators: the commands' rules given to no one"),
    Mutant("acl-queries-for-every-user", "headd/bus/access.py",
           '{"rules": ["commands", "replies"], "subjects": ["commanders"]}',
           '{"rules": ["commands"], "subjects": ["users"]}, '
           '{"rules": ["replies"], "subjects": ["commanders"]}',
           _t(T_ACCESS, "test_an_observer_may_subscribe_but_its_commands_are_refused"),
           "only the egress (the reply) is held back: a viewer's command runs unanswered"),
    Mutant("acl-commands-egress-only", "headd/bus/access.py",
           '{"id": "commands", "permission": "allow", "flows": ["ingress"],',
           '{"id": "commands", "permission": "allow", "flows": ["egress"],',
           _t(T_ACCESS, "test_an_operator_is_accepted"),
           "the daemon's commands rule on the egress flow only: no operator can command"),
    Mutant("router-acl-egress-only", "headd/bus/access.py",
           '{"id": "no-commands", "permission": "deny", "flows": ["ingress"],',
           '{"id": "no-commands", "permission": "deny", "flows": ["egress"],',
           _t(T_ACCESS, "test_commands_through_a_router_that_logs_in_to_the_daemon"),
           "the router holds back replies only: a viewer's query reaches the daemon"),
    Mutant("router-acl-publishing-egress-only", "headd/bus/access.py",
           '{"id": "no-publishing", "permission": "deny", "flows": ["ingress"],',
           '{"id": "no-publishing", "permission": "deny", "flows": ["egress"],',
           _t(T_ACCESS, "test_commands_through_a_router_that_logs_in_to_the_daemon"),
           "the router lets a client publish into the daemon's keys"),
    # ---- our own, on the new fault handling ----------------------------------------------
    Mutant("plausible-no-travel-check", "drivers/readings.py",
           "if not (math.isfinite(deg) and lo <= deg <= hi):",
           "if not math.isfinite(deg):",
           _t(T_IFACE, "test_a_position_beyond_the_soft_limits_and_margin_is_refused_and_not_"
              "kept"),
           "a position 5000 deg beyond the travel is taken as true"),
    Mutant("plausible-margin-doubled", "drivers/readings.py",
           "lo, hi = axis.min_deg - margin_deg, axis.max_deg + margin_deg",
           "lo, hi = axis.min_deg - 2 * margin_deg, axis.max_deg + 2 * margin_deg",
           _t(T_IFACE, "test_a_position_beyond_the_soft_limits_and_margin_is_refused_and_not_"
              "kept"),
           "the margin beyond the soft limits is not the configured one"),
    Mutant("plausible-no-jump-check", "drivers/readings.py",
           "if jump > reach:", "if jump > reach + 360.0:",
           _t(T_IFACE, "test_a_jump_faster_than_the_axis_moves_is_refused_until_the_reads_"
              "agree_again"),
           "a position that jumped faster than the axis moves is taken as true"),
    Mutant("plausible-kept-before-check", "drivers/readings.py",
           "            check_plausible(self.model, {name: state}, self.last,\n",
           "            self.last = {**self.last, name: state}\n"
           "            check_plausible(self.model, {name: state}, self.last,\n",
           _t(T_IFACE, "test_a_position_beyond_the_soft_limits_and_margin_is_refused_and_not_"
              "kept"),
           "an impossible state is kept as the last state (and published)"),
    Mutant("stale-retried", "drivers/trc.py",
           "            except StaleReplyError:\n"
           "                # Never re-sent: a controller an exchange behind would answer the "
           "copy\n"
           "                # with the first one's reply, and the copy would pass.\n"
           "                self.failed_transactions += 1\n"
           "                raise\n", "",
           _t(T_TRC, "test_a_reply_one_exchange_late_is_caught_and_never_sent_again"),
           "a late reply makes the driver send its request again (and the copy passes)"),
    Mutant("stale-count-unchecked", "drivers/trc.py",
           "    if len(got) != answers:\n", "    if len(got) < answers:\n",
           _t(T_TRC, "test_a_reply_one_exchange_late_is_caught_and_never_sent_again"),
           "a reply with more answers than asked (another request's) is taken"),
    Mutant("stale-forms-unchecked", "drivers/trc.py",
           "        if not dialect.answer_fits(form, answer):\n",
           "        if not answer:\n",
           _t(T_TRC, "test_each_answer_must_have_the_form_its_request_asks_for"),
           "an answer of the wrong form (text for a number) is taken"),
    Mutant("dialect-ambiguity-unchecked", "drivers/dialect.py",
           "    _check_round_trips(dialect, source)\n", "",
           _t("tests/drivers/test_dialect.py",
              "test_a_bad_table_is_refused_naming_the_file_and_the_key"),
           "a lab's dialect whose kill reads back as a homing is taken"),
    Mutant("dialect-longest-match", "drivers/pmac.py",
           "(best is None or m.end() > best[1].end())", "best is None",
           _t("tests/drivers/test_dialect.py", "test_a_lab_may_add_error_codes_and_rename_forms"),
           "the first form that matches is the command, not the longest: I122=2 reads as a "
           "query of I122 followed by garbage (the table's own check refuses it)"),
    Mutant("verify-identity-unchecked", "drivers/trc.py",
           "        if answer.strip() != expected:\n", "        if not answer.strip():\n",
           _t(T_TRC, "test_a_reply_one_exchange_late_is_caught_and_never_sent_again"),
           "the link check passes a controller that lags an exchange behind"),
    Mutant("refused-query-is-its-say", "drivers/trc.py",
           "                if query:\n", "                if False:\n",
           _t(T_TRC, "test_a_refused_state_query_is_never_the_controllers_say"),
           "a refused state query is taken as a refused command, not a fault"),
    Mutant("refused-query-not-link-error", "drivers/errors.py",
           "(NotAvailableError, HeadTimeoutError, RefusedQueryError)",
           "(NotAvailableError, HeadTimeoutError)",
           _t(T_TRC, "test_a_refused_state_query_is_never_the_controllers_say"),
           "a controller that refuses every query is no fault"),
    Mutant("pending-stop-not-sent-first", "headd/daemon/recovery.py",
           "        if state.stop_pending.is_set():\n"
           "            motion.stop()                    # before anything else goes to the "
           "axes\n"
           "            state.stop_pending.clear()\n", "",
           _t(T_FAULTS, "test_a_stop_sent_while_the_link_is_down_is_sent_first_and_keeps_the_"
              "head_from_homing"),
           "a stop kept during a fault is not the first thing sent when the link is back"),
    Mutant("pending-stop-rehomes", "headd/daemon/recovery.py",
           "        if state.stop_pending.is_set():\n            state.cancel.set()\n", "",
           _t(T_FAULTS, "test_a_stop_the_moment_the_link_fails_keeps_the_head_from_homing"),
           "a stop kept during a fault does not keep the recovery from re-homing"),
    Mutant("stop-in-fault-dropped", "headd/daemon/commands.py",
           "        state.stop_pending.set()\n        return {", "        return {",
           _t(T_FAULTS, "test_a_stop_the_moment_the_link_fails_keeps_the_head_from_homing"),
           "a stop the controller cannot take is answered, then forgotten by the recovery"),
    Mutant("bus-any-head-prefix", "headd/bus/service.py",
           "        if asked != key:\n",
           '        if asked != key and not asked.endswith(f"/cmd/{name}"):\n',
           _t(T_BUS, "test_a_query_that_is_not_exactly_one_command_key_runs_nothing"),
           "a wildcard on the head (headd/*/cmd/fixate) runs the command"),
    Mutant("payload-limit-16x", "headd/bus/messages.py",
           "    if size > MAX_PAYLOAD_BYTES:\n", "    if size > 16 * MAX_PAYLOAD_BYTES:\n",
           _t(T_BUS, "test_bad_commands_get_an_error_reply_and_nothing_moves"),
           "payloads of up to 64 KiB are parsed"),
    Mutant("message-limit-removed", "headd/bus/session.py",
           '        cfg.insert_json5("transport/link/rx/max_message_size", '
           'str(MAX_MESSAGE_BYTES))\n', "",
           _t(T_FLOOD),
           "the daemon takes in messages of up to Zenoh's 1 GiB: a flood holds hundreds of MB"),
    Mutant("shared-memory-on", "headd/bus/session.py",
           '        cfg.insert_json5("transport/shared_memory/enabled", "false")\n', "",
           _t(T_FLOOD),
           "a local client's payloads go through shared memory, past the message limit"),
    Mutant("signal-usr1-default", "headd/daemon/signals.py",
           'IGNORED_SIGNALS = ("SIGUSR1", ', "IGNORED_SIGNALS = (",
           _t(T_SIGNALS, "test_signals_that_mean_nothing_to_headd_are_logged_and_ignored"),
           "SIGUSR1 kills the daemon with the axes moving"),
    Mutant("signal-pwr-default", "headd/daemon/signals.py",
           '"SIGXCPU", "SIGPWR")', '"SIGXCPU")',
           _t(T_SIGNALS, "test_a_signal_that_asks_to_end_stops_the_axes_like_sigterm"),
           "SIGPWR kills the daemon without stopping the axes"),
    Mutant("signal-default-at-exit", "headd/daemon/signals.py",
           "signal.signal(signum, signal.SIG_IGN)", "signal.signal(signum, signal.SIG_DFL)",
           _t(T_SIGNALS, "test_a_burst_of_sigterms_still_exits_0"),
           "a SIGTERM while the interpreter finalises ends the exit by the signal"),
    Mutant("sim-drop-negative", "sim/faults.py",
           'if kind == "P" and not 0.0 <= value <= 1.0:', 'if kind == "P" and not value <= 1.0:',
           _t(T_SIMFAULTS, "test_a_bad_fault_line_gets_one_clear_error"),
           "headd sim takes 'drop -1' (a probability below 0)"),
    Mutant("config-reconnect-unbounded", "headd/config/sections.py",
           "first wait before reopening a lost serial \"\n"
           "                                         \"link (doubled after each failed "
           "attempt), 0.01-60 s\",\n                                         low=0.01, "
           "high=60.0)",
           "first wait before reopening a lost serial \"\n"
           "                                         \"link (doubled after each failed "
           "attempt), 0.01-60 s\",\n                                         low=0.0, "
           "high=60.0)",
           _t(T_CONFIG, "test_invalid_config_names_key_value_and_allowed"),
           "daemon.reconnect_initial_s = 1e-300 passes: the daemon spins on a lost link"),
    Mutant("superseding-job-outlives-failure", "headd/daemon/jobs.py",
           "                if successor is not None and ending in (\"stopped\", \"failed\"):",
           "                if successor is not None and ending == \"stopped\":",
           _t(T_JOBS, "test_what_ends_a_job_with_a_failure_keeps_the_one_that_took_over_from_"
              "starting"),
           "a move queued to take over from one that failed (a fault) starts all the same"),
    # ---- the ones a second adversarial review found unnoticed (issue 28, item 11) -------
    Mutant("shutdown-no-cancel", "headd/daemon/core.py",
           "        self.cancel.set()\n        self.stopping.set()\n\n    def _thread_died(",
           "        self.stopping.set()\n\n    def _thread_died(",
           _t(T_SIGNALS, "test_a_sigterm_during_a_move_ends_the_move_at_once_not_when_it_"
              "arrives"),
           "a SIGTERM during a move lets the move run to its end before the axes stop"),
    Mutant("stop-before-open-ignored", "headd/daemon/commands.py",
           "                    state.cancel.set()           # seen by the homing to come: "
           "no HM at all\n",
           "                    pass\n",
           _t(T_START, "test_a_stop_before_the_controller_is_open_keeps_the_head_from_homing"),
           "a stop before the controller is open is answered stopped and the head homes"),
    Mutant("move-timeout-10x", "headd/daemon/commands.py",
           "timeout_s=2.0 + 2.0 * longest / fraction",
           "timeout_s=20.0 + 20.0 * longest / fraction",
           _t(T_MOVE, "test_a_move_that_never_settles_gives_up_after_2_s_and_twice_its_time"),
           "a move that never settles is waited for 10 times longer"),
    Mutant("jog-stop-keeps-pending", "headd/jog.py",
           "        self.pending, self.targets = {}, {}\n        try:\n"
           "            reply = self.client.call(\"stop\"",
           "        try:\n            reply = self.client.call(\"stop\"",
           _t(T_JOG, "test_a_stop_forgets_the_steps_pressed_so_no_tick_after_it_moves_an_axis"),
           "the next tick after a stop sends the steps pressed before it, no key pressed"),
    Mutant("recovery-failed-attempt-no-stop", "headd/daemon/recovery.py",
           "                if motion.is_open:\n                    safe_stop(motion)\n"
           "                self._wait_alive(delay)\n",
           "                self._wait_alive(delay)\n",
           _t(T_FAULTS, "test_a_failed_recovery_attempt_stops_the_homing_it_started"),
           "a failed recovery attempt leaves the axes homing through its backoff"),
    Mutant("idle-link-check-10s", "headd/daemon/recovery.py",
           "LINK_CHECK_S = 1.0 ", "LINK_CHECK_S = 10.0",
           _t(T_FAULTS, "test_the_idle_link_is_checked_about_once_a_second"),
           "an idle daemon checks its link every 10 s, not every second"),
    Mutant("plausible-jump-one-way", "drivers/readings.py",
           "jump = abs(deg - before.position_deg)", "jump = deg - before.position_deg",
           _t(T_IFACE, "test_a_jump_just_past_the_reach_is_refused_either_way_and_one_within_"
              "it_taken"),
           "a position that jumped downwards faster than the axis moves is taken as true"),
    Mutant("plausible-reach-10x", "drivers/readings.py",
           "reach = _SPEED_TOLERANCE * axis.speed_deg_s * seconds + margin_deg",
           "reach = 10 * (_SPEED_TOLERANCE * axis.speed_deg_s * seconds + margin_deg)",
           _t(T_IFACE, "test_a_jump_just_past_the_reach_is_refused_either_way_and_one_within_"
              "it_taken"),
           "a jump up to 10 times what the axis can move is taken as true"),
    Mutant("skew-one-way", "headd/skew.py",
           "if abs(skew) <= self.max_skew_s:", "if skew <= self.max_skew_s:",
           _t(T_SKEW, "test_a_late_left_image_is_dropped_as_a_late_right_one_is"),
           "a pair whose left image is late passes the skew check"),
    Mutant("superseding-job-outlives-stop", "headd/daemon/jobs.py",
           'ending in ("stopped", "failed"):', 'ending in ("failed",):',
           _t(T_JOBS, "test_a_stop_keeps_the_move_that_took_over_from_starting_after_a_"
              "recovery_clears_it"),
           "a move queued to take over from one a stop ended starts once a recovery has "
           "cleared the stop's cancel"),
    # ---- issue 28: the calibrations' poses and file ------------------------------------
    Mutant("calibration-poses-unchecked", "headd/calibration/head.py",
           "driver to refuse it.\"\"\"\n    for pose in poses:\n",
           "driver to refuse it.\"\"\"\n    for pose in ():\n",
           _t(T_CALIBRATION_INTERRUPT,
              "test_calibrate_head_refuses_a_pose_beyond_a_limit_before_anything_moves",
              "test_calibrate_check_refuses_its_poses_beyond_a_limit_before_anything_moves"),
           "a pose beyond a soft limit: the head homed and moved through the poses before "
           "it, and the driver alone refuses it"),
    Mutant("calibration-file-in-place", "headd/calibration/file.py",
           '        with os.fdopen(fd, "w") as f:\n            f.write(calibration_toml(cal))\n'
           "        os.replace(tmp, target)\n",
           "        os.close(fd)\n        os.unlink(tmp)\n"
           '        with open(target, "w") as f:\n            f.write(calibration_toml(cal))\n',
           _t(T_CALIBRATION_FILE),
           "the calibration file written in place: a full disk truncates the previous good "
           "file"),
    Mutant("trc-interrupted-reply-left", "drivers/trc.py",
           "                if sent:\n"
           "                    self._discard_reply(ser, line, reply)\n", "",
           _t(T_CALIBRATION_INTERRUPT,
              "test_a_request_a_signal_cuts_short_leaves_no_reply_for_the_stop"),
           "the stop after a signal reads the reply of the request the signal cut short "
           "(a StaleReplyError): the axes are left to close()'s second stop"),
    # ---- issue 28: the page of headd web ----------------------------------------------
    Mutant("web-origin-host-name-only", "headd/web/access.py",
           '    return origin is None or origin == f"http://{request.host}"',
           "    return origin is None or urlsplit(origin).hostname == "
           "urlsplit(f\"//{request.host}\").hostname",
           _t(T_WEB_ACCESS, "test_another_port_of_this_host_is_another_origin"),
           "another port of the same host (another program's page) may command the head"),
    Mutant("web-jog-absolute", "headd/web/server.py",
           "            return {\"axes\": axes, \"relative\": True}",
           "            return {\"axes\": axes}",
           _t(T_WEB_ACCESS, "test_the_pages_jog_is_relative_to_where_the_head_is"),
           "a +1 deg jog from pan 40 goes to pan 1"),
    Mutant("web-host-unchecked", "headd/web/access.py",
           "        return (parts.hostname or \"\") in self.hosts and (port or 80) == self.port",
           "        return True",
           _t(T_WEB_ACCESS, "test_a_host_not_the_servers_own_is_refused_on_every_route",
              "test_a_dns_rebinding_page_cannot_move_the_head"),
           "a page of any site whose name resolves here (DNS rebinding) is served"),
    Mutant("web-stop-as-a-command", "headd/web/commands.py",
           "        if name == \"stop\":", "        if name == \"stop!\":",
           _t(T_WEB_ACCESS, "test_a_page_without_the_login_watches_and_may_stop_but_not_"
              "command"),
           "a page's stop goes the commands' way: refused to a watcher, bounded as they are"),
    Mutant("web-in-flight-unbounded", "headd/web/commands.py",
           "        elif self.in_flight >= MAX_IN_FLIGHT:", "        elif False:",
           _t(T_WEB_ACCESS, "test_a_pages_commands_beyond_its_bound_are_refused_at_once"),
           "a page's commands pile up at the daemon without bound"),
    Mutant("web-no-header-timeout", "headd/web/server.py",
           "handle_signals=False,\n                           "
           "keepalive_timeout=HEADER_TIMEOUT_S, ",
           "handle_signals=False,\n                           ",
           _t(T_WEB_BOUNDS, "test_a_request_whose_headers_never_end_is_closed"),
           "a request whose headers never end holds its connection for an hour"),
]


def check(mutants: list[Mutant], root: Path = ROOT) -> list[dict[str, Any]]:
    """The mutants whose old text is not in their file exactly once, and why."""
    bad = []
    names = [m.name for m in mutants]
    for m in mutants:
        path = root / m.file
        why = None
        if names.count(m.name) > 1:
            why = "its name is not unique"
        elif not path.is_file():
            why = f"no file {m.file}"
        elif m.old == m.new:
            why = "the new text is the old one"
        else:
            found = path.read_text(encoding="utf-8").count(m.old)
            if found != 1:
                why = f"its old text occurs {found} times in {m.file}, not once"
        if why:
            bad.append({"name": m.name, "file": m.file, "refused": why})
    return bad


def _failed(output: str) -> list[str]:
    """The tests pytest's short summary names as failed (``-rfE``)."""
    return [m.group(1) for line in output.splitlines()
            if (m := re.match(r"(?:FAILED|ERROR) (tests/\S+)", line))][:10]


def copy_tree(root: Path, tree: Path) -> None:
    """``root`` copied to ``tree``, each folder that pyproject.toml's package-dir installs
    under another name (``drivers/`` as ``headd.drivers``) linked in at that name, so that
    the copy imports its own code."""
    shutil.copytree(root, tree, ignore=_SKIP, symlinks=True)
    with open(tree / "pyproject.toml", "rb") as f:
        package_dir = tomllib.load(f).get("tool", {}).get("setuptools", {}).get(
            "package-dir", {})
    for package, folder in package_dir.items():
        place = tree.joinpath(*package.split("."))
        if Path(folder) != place.relative_to(tree) and not place.exists():
            os.symlink(os.path.relpath(tree / folder, place.parent), place)


def imports_the_copy(root: Path = ROOT) -> list[str]:
    """The packages that a copy of ``root`` imports from elsewhere (it must be none)."""
    with open(root / "pyproject.toml", "rb") as f:
        packages = list(tomllib.load(f)["tool"]["setuptools"]["package-dir"])
    with tempfile.TemporaryDirectory(prefix="headd-mutant-") as tmp:
        tree = Path(tmp) / "tree"
        copy_tree(root, tree)
        code = ("import importlib, sys\n"
                "for name in sys.argv[1:]:\n"
                "    print(name, importlib.import_module(name).__file__)")
        out = subprocess.run([sys.executable, "-c", code, *packages], cwd=tree, text=True,
                             capture_output=True, timeout=120, check=True).stdout
        return [line for line in out.splitlines()
                if not Path(line.split(" ", 1)[1]).resolve().is_relative_to(tree.resolve())]


def run(mutant: Mutant | None, tests: tuple[str, ...], timeout_s: float,
        root: Path = ROOT) -> dict[str, Any]:
    """Copy the tree, apply ``mutant`` (None: unmutated), run ``tests``: the outcome."""
    with tempfile.TemporaryDirectory(prefix="headd-mutant-") as tmp:
        tree = Path(tmp) / "tree"
        copy_tree(root, tree)
        if mutant is not None:
            path = tree / mutant.file
            text = path.read_text(encoding="utf-8")
            path.write_text(text.replace(mutant.old, mutant.new, 1), encoding="utf-8")
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        env["PYTHONDONTWRITEBYTECODE"] = "1"
        cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
               "-o", "addopts=-rfE", *tests]
        t0 = time.monotonic()
        # A session of its own: on a timeout the whole group it started goes, nothing else.
        proc = subprocess.Popen(cmd, cwd=tree, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, start_new_session=True)
        try:
            output, _ = proc.communicate(timeout=timeout_s)
            timed_out = False
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            output, _ = proc.communicate()
            timed_out = True
        seconds = round(time.monotonic() - t0, 1)
    code = proc.returncode
    tail = output.strip().splitlines()[-1:] if output.strip() else [""]
    if timed_out or code == 1:
        outcome = "killed"
    elif code == 0:
        outcome = "survived" if mutant is not None else "passed"
    else:                        # interrupted, internal error, usage, no tests collected
        outcome = "error"
    result: dict[str, Any] = {"outcome": outcome, "seconds": seconds, "pytest_exit": code,
                              "summary": tail[0][:200]}
    if timed_out:
        result["timed_out_after_s"] = timeout_s
    if outcome in ("killed", "error"):
        result["failed"] = _failed(output)
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", action="append", default=[], metavar="NAME",
                        help="run only this mutant (repeatable)")
    parser.add_argument("--list", action="store_true", help="list the mutants and exit")
    parser.add_argument("--baseline", action="store_true",
                        help="first run each selection on the unmutated tree: it must pass")
    parser.add_argument("--jobs", type=int, default=1,
                        help="mutants run at once (the tests are timing-sensitive: 1)")
    parser.add_argument("--timeout", type=float, default=600.0,
                        help="seconds for one mutant's tests; past it, killed")
    parser.add_argument("--root", type=Path, default=ROOT,
                        help="the tree to copy and mutate (default: the one this file is in)")
    parser.add_argument("--tests", nargs="+", metavar="TEST",
                        help="run these tests against each mutant instead of its own (to "
                        "find out whether any test kills it)")
    args = parser.parse_args(argv)
    chosen = [m for m in MUTANTS if not args.only or m.name in args.only]
    unknown = sorted(set(args.only) - {m.name for m in MUTANTS})
    if unknown:
        parser.error(f"no mutant {', '.join(unknown)}; --list shows them")
    if args.list:
        for m in chosen:
            print(f"{m.name}\t{m.file}\t{' '.join(m.tests)}")
        return 0
    root = args.root.resolve()
    refused = check(chosen, root)
    if refused:
        json.dump({"refused": refused}, sys.stdout, indent=1)
        print()
        return 2
    elsewhere = imports_the_copy(root)
    if elsewhere:
        json.dump({"the copy imports from elsewhere": elsewhere}, sys.stdout, indent=1)
        print()
        return 2
    report: dict[str, Any] = {"root": str(root), "python": sys.executable, "mutants": []}
    if args.baseline:
        selections = sorted({m.tests for m in chosen})
        with ThreadPoolExecutor(max(1, args.jobs)) as pool:
            base = dict(zip(selections, pool.map(lambda s: run(None, s, args.timeout, root),
                                                 selections), strict=True))
        report["baseline"] = [{"tests": list(s), **r} for s, r in base.items()]
        print(f"baseline: {sum(r['outcome'] == 'passed' for r in base.values())} of "
              f"{len(base)} selections pass unmutated", file=sys.stderr)

    def one(m: Mutant) -> dict[str, Any]:
        result = run(m, tuple(args.tests) if args.tests else m.tests, args.timeout, root)
        print(f"{result['outcome']:8} {m.name} ({result['seconds']} s)", file=sys.stderr)
        return {"name": m.name, "file": m.file, "why": m.why,
                "tests": args.tests or list(m.tests), **result}

    with ThreadPoolExecutor(max(1, args.jobs)) as pool:
        report["mutants"] = list(pool.map(one, chosen))
    outcomes = [r["outcome"] for r in report["mutants"]]
    report["totals"] = {k: outcomes.count(k) for k in ("killed", "survived", "error")}
    if args.baseline:
        failing = [r for r in report["baseline"] if r["outcome"] != "passed"]
        report["totals"]["selections_failing_unmutated"] = len(failing)
    json.dump(report, sys.stdout, indent=1)
    print()
    ok = outcomes.count("killed") == len(outcomes) and not report["totals"].get(
        "selections_failing_unmutated")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
