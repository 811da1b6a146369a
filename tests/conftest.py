"""Fixtures shared by the suite: the pty simulator and drivers opened on it."""

from __future__ import annotations

import os
import socket
from collections.abc import Iterator

import pytest

from headd.drivers.clock import WALL_CLOCK
from headd.drivers.model import KIEL
from headd.drivers.trc import TrcController
from headd.sim.mechanics import SimHead
from headd.sim.pmac_server import PmacServer

# Power-on joint angles away from the home switch, so that homing has to move.
POWER_ON = {"pan": 3.0, "tilt": -2.0, "left_vergence": 1.5, "right_vergence": -1.0}


@pytest.fixture
def sim_head() -> SimHead:
    return SimHead(KIEL, WALL_CLOCK, power_on_deg=POWER_ON)


@pytest.fixture
def pmac_server(sim_head: SimHead, tmp_path) -> Iterator[PmacServer]:
    server = PmacServer(sim_head, baudrate=115200, link_path=str(tmp_path / "ttyTRC"))
    server.start()
    yield server
    server.stop()


@pytest.fixture
def trc(pmac_server: PmacServer) -> Iterator[TrcController]:
    ctl = TrcController(KIEL, port=pmac_server.port, baudrate=115200, timeout_s=0.3)
    ctl.open()
    yield ctl
    ctl.close()


@pytest.fixture
def homed_trc(trc: TrcController) -> TrcController:
    trc.activate()
    trc.home()
    trc.wait_homed(timeout_s=10.0)
    return trc


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def silent_pty() -> Iterator[str]:
    """A pty nobody answers on: a controller that is switched off."""
    master, slave = os.openpty()
    yield os.ttyname(slave)
    os.close(master)
    os.close(slave)


@pytest.fixture
def modbus_server(sim_head: SimHead) -> Iterator["ModbusServer"]:
    """The simulated drives on Modbus TCP and RTU, answering at once."""
    from headd.sim.modbus_server import ModbusServer

    with ModbusServer(sim_head) as server:
        yield server


@pytest.fixture
def modbus(modbus_server) -> Iterator["ModbusController"]:
    """The Modbus driver over TCP to the simulated drives, opened."""
    from headd.drivers.modbus import ModbusController

    ctl = ModbusController(KIEL, port=modbus_server.tcp_address, transport="tcp",
                           timeout_s=0.5, retries=0)
    ctl.open()
    yield ctl
    ctl.close()


@pytest.fixture
def homed_modbus(modbus) -> "ModbusController":
    modbus.activate()
    modbus.home()
    modbus.wait_homed(timeout_s=10.0)
    return modbus
