"""Two "hosts" on one machine: Linux network namespaces joined by a veth pair.

The bench deployment is split: PX4 bridge and attitude controller on the onboard computer,
the rest on the ground station, over DDS. ``morpho run --onboard-netns NAME`` rehearses that
split here: the onboard nodes (and the simulator, which stands in for the vehicle) run in
namespace NAME, the runner and the ground nodes in the namespace the runner was started in.
This module creates such a pair, cuts and restores its link, and tells each side the other
side's addresses (what Fast DDS needs as static peers, see :func:`dds_env`).

Everything goes through iproute2 (``ip``) and needs root (CAP_NET_ADMIN, CAP_SYS_ADMIN).
The namespaces contain only their loopback and their end of the veth: DDS traffic in them
can reach nothing but the other namespace.

``morpho netns up|down|cut|restore|status`` is the command-line face (``--help``).
"""
from __future__ import annotations

import argparse
import ipaddress
import json
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

NETNS_DIR = Path("/run/netns")


class NetnsError(RuntimeError):
    """A namespace operation failed; the message names the command and what it printed."""


@dataclass(frozen=True)
class SplitPair:
    """Namespaces ``ground`` and ``onboard`` joined by veth ``<ground_dev>`` <-> ``<onboard_dev>``."""
    ground: str
    onboard: str
    ground_addr: str = "10.251.0.1"
    onboard_addr: str = "10.251.0.2"
    prefix_len: int = 24

    @property
    def ground_dev(self) -> str:
        return _dev_name(self.ground)

    @property
    def onboard_dev(self) -> str:
        return _dev_name(self.onboard)


def _dev_name(ns: str) -> str:
    # interface names are at most 15 characters
    return ("v-" + re.sub(r"[^A-Za-z0-9_.-]", "", ns))[:15]


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    ip = shutil.which("ip")
    if ip is None:
        raise NetnsError("iproute2's 'ip' command is not installed (Debian: apt-get install iproute2)")
    r = subprocess.run([ip, *args], capture_output=True, text=True, timeout=30)
    if check and r.returncode != 0:
        raise NetnsError(f"'ip {' '.join(args)}' failed (exit {r.returncode}): {r.stderr.strip() or r.stdout.strip()}")
    return r


def check_usable() -> None:
    """Raise NetnsError unless this process can create and enter namespaces."""
    if os.geteuid() != 0:
        raise NetnsError("network namespaces need root (CAP_NET_ADMIN and CAP_SYS_ADMIN)")
    _ip("-V")


def exists(name: str) -> bool:
    return (NETNS_DIR / name).exists()


def valid_name(name: str) -> bool:
    return bool(re.fullmatch(r"[A-Za-z0-9_.-]{1,32}", name)) and name not in (".", "..")


def create_pair(pair: SplitPair) -> None:
    """Create both namespaces, the veth pair and the addresses; bring every link up.

    A half-made pair (a step failed) is removed again before the error is raised."""
    for name in (pair.ground, pair.onboard):
        if not valid_name(name):
            raise NetnsError(f"namespace name {name!r}: use 1-32 letters, digits, '_', '.', '-'")
        if exists(name):
            raise NetnsError(f"namespace {name!r} already exists (morpho netns down first)")
    try:
        net = ipaddress.ip_interface(f"{pair.ground_addr}/{pair.prefix_len}").network
        onboard_ip = ipaddress.ip_address(pair.onboard_addr)
    except ValueError as exc:
        raise NetnsError(f"bad address: {exc}") from None
    if onboard_ip not in net or pair.onboard_addr == pair.ground_addr:
        raise NetnsError(f"addresses {pair.ground_addr} and {pair.onboard_addr} must differ and share "
                         f"one /{pair.prefix_len} network")
    check_usable()
    try:
        _ip("netns", "add", pair.ground)
        _ip("netns", "add", pair.onboard)
        _ip("link", "add", pair.ground_dev, "netns", pair.ground, "type", "veth",
            "peer", "name", pair.onboard_dev, "netns", pair.onboard)
        for ns, dev, addr in ((pair.ground, pair.ground_dev, pair.ground_addr),
                              (pair.onboard, pair.onboard_dev, pair.onboard_addr)):
            _ip("-n", ns, "addr", "add", f"{addr}/{pair.prefix_len}", "dev", dev)
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "link", "set", dev, "up")
    except NetnsError:
        delete_pair(pair)
        raise


def delete_pair(pair: SplitPair) -> None:
    """Remove both namespaces (their veth ends go with them); missing ones are ignored."""
    for name in (pair.ground, pair.onboard):
        if exists(name):
            _ip("netns", "del", name, check=False)


def set_link(pair: SplitPair, up: bool) -> None:
    """Cut (``up=False``) or restore the link, as a cable pulled at the onboard end."""
    _ip("-n", pair.onboard, "link", "set", pair.onboard_dev, "up" if up else "down")


def _link(ns: str, dev: str) -> dict:
    return json.loads(_ip("-n", ns, "-s", "-j", "link", "show", "dev", dev).stdout)[0]


def link_counters(ns: str, dev: str) -> dict:
    """{'rx_bytes', 'tx_bytes', 'rx_packets', 'tx_packets'} of ``dev`` in namespace ``ns``."""
    stats = _link(ns, dev)["stats64"]
    return {"rx_bytes": stats["rx"]["bytes"], "tx_bytes": stats["tx"]["bytes"],
            "rx_packets": stats["rx"]["packets"], "tx_packets": stats["tx"]["packets"]}


def link_is_up(ns: str, dev: str) -> bool:
    """Is ``dev`` in namespace ``ns`` administratively up (not cut)?"""
    return "UP" in _link(ns, dev).get("flags", [])


def ipv4_addresses(ns: str | None = None) -> list[str]:
    """Global-scope IPv4 addresses of namespace ``ns`` (None: this process's namespace)."""
    args = (["-n", ns] if ns else []) + ["-4", "-o", "addr", "show", "scope", "global"]
    r = _ip(*args)
    return [m.group(1) for m in re.finditer(r"\binet (\d+\.\d+\.\d+\.\d+)/", r.stdout)]


def same_netns(pid: int, name: str) -> bool:
    """Is process ``pid`` inside the named namespace?"""
    try:
        return os.stat(f"/proc/{pid}/ns/net").st_ino == os.stat(NETNS_DIR / name).st_ino
    except OSError:
        return False


def exec_prefix(name: str) -> list[str]:
    """Command prefix that runs a program in namespace ``name`` (same pid: ``ip`` execs it)."""
    return [shutil.which("ip") or "ip", "netns", "exec", name]


def dds_env(peers: list[str]) -> dict:
    """Environment for a ROS 2 process that must reach DDS participants at ``peers``.

    Discovery stays restricted (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: no multicast);
    the other host is reached through ROS_STATIC_PEERS, unicast. Fast DDS's shared-memory
    transport is switched off (UDPv4 only): both namespaces see the same /dev/shm, and the
    data would otherwise bypass the link that a split test cuts."""
    return {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": ";".join(peers),
            "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}


# --------------------------------------------------------------------------- CLI

def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="morpho netns",
        description="Two network namespaces joined by a veth pair, to rehearse the split deployment "
                    "(onboard computer + ground station) on one machine. Needs root. Typical use: "
                    "'morpho netns up', then 'ip netns exec morpho_ground morpho run --onboard-netns "
                    "morpho_onboard', 'morpho netns cut' to pull the cable, 'morpho netns down'.")
    ap.add_argument("action", choices=("up", "down", "cut", "restore", "status"))
    ap.add_argument("--ground", default="morpho_ground", help="ground-station namespace")
    ap.add_argument("--onboard", default="morpho_onboard", help="onboard-computer namespace")
    ap.add_argument("--ground-addr", default="10.251.0.1", help="ground end of the veth")
    ap.add_argument("--onboard-addr", default="10.251.0.2", help="onboard end of the veth")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    pair = SplitPair(args.ground, args.onboard, args.ground_addr, args.onboard_addr)
    try:
        if args.action == "up":
            create_pair(pair)
            print(f"{pair.ground} ({pair.ground_addr}, {pair.ground_dev}) <-> "
                  f"{pair.onboard} ({pair.onboard_addr}, {pair.onboard_dev}): up")
        elif args.action == "down":
            check_usable()
            delete_pair(pair)
            print(f"{pair.ground}, {pair.onboard}: removed")
        else:
            for name in (pair.ground, pair.onboard):
                if not exists(name):
                    raise NetnsError(f"namespace {name!r} does not exist (morpho netns up first)")
            check_usable()
            if args.action in ("cut", "restore"):
                set_link(pair, up=args.action == "restore")
            c = link_counters(pair.onboard, pair.onboard_dev)
            up = link_is_up(pair.onboard, pair.onboard_dev)
            print(f"{pair.onboard}/{pair.onboard_dev}: {'UP' if up else 'DOWN'}, "
                  f"rx {c['rx_bytes']} B, tx {c['tx_bytes']} B")
    except NetnsError as exc:
        print(f"morpho netns: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
