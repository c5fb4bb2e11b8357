"""Test support, one copy of each helper: processes, ports, Zenoh probes, the Stack, a fake drone, /proc.

- processes: the process manager (children stopped by pid at teardown), stopped_at_the_end (a module
  fixture's), start_router, run_module
- net, wait: free ports, private loopback addresses, wait_until
- zenoh_io: client configs, Collector (decoded messages), Inbox (raw payloads), get_one, wait_alive
- stack: Stack.start(procs, endpoint, services, ids, config), wired as deploy/wiring.py wires run_all.sh;
  start_wired, one service so wired on a Zenoh config of its own
- probe: Probe, one drone's truth, events, state, status and pose
- run_all: RunAll, ./deploy/run_all.sh as a child with the pids it reports
- fake_drone: FakeDrone, a UDP socket standing in for a Tello
- messages: pose, state_frame, driver_status, hand-made messages naming only the fields a case is about
- netns: network namespaces (root only) and commands run inside them
- procstat: CPU and memory of a process from /proc
"""

from tests.support.fake_drone import FakeDrone, fake_drone, state_text
from tests.support.net import (
    free_tcp_port,
    free_udp_port,
    private_loopback_base,
    udp_port_free,
    wait_for_port,
)
from tests.support.probe import Probe, truth_now
from tests.support.processes import ROOT, Proc, Processes, run_module, start_router, stopped_at_the_end
from tests.support.procstat import ProcSampler, Usage, cpu_seconds, rss_mb
from tests.support.stack import Stack, start_wired, write_config
from tests.support.wait import wait_until
from tests.support.zenoh_io import BLOCK, Collector, Inbox, client_config, get_one, wait_alive

__all__ = [
    "BLOCK",
    "ROOT",
    "Collector",
    "FakeDrone",
    "Inbox",
    "Probe",
    "Proc",
    "ProcSampler",
    "Processes",
    "Stack",
    "Usage",
    "client_config",
    "cpu_seconds",
    "fake_drone",
    "free_tcp_port",
    "free_udp_port",
    "get_one",
    "private_loopback_base",
    "rss_mb",
    "run_module",
    "start_router",
    "start_wired",
    "stopped_at_the_end",
    "truth_now",
    "state_text",
    "udp_port_free",
    "wait_alive",
    "wait_for_port",
    "wait_until",
    "write_config",
]
