"""PX4 offboard protocol logic: link tracking, command/ACK bookkeeping, the offboard sequence.

No rclpy, no sockets; MAVLink's and PX4's constants are pymavlink's. Every class takes the time ``t`` (seconds, any
monotonic clock: the node passes its ROS clock, tests a fake one) and explicit inputs, and
returns what must be sent; nothing here blocks or reads a clock.

PX4 facts this module is built on (checked against PX4-Autopilot ``Commander.cpp`` and
``mavlink_receiver.cpp``; DESIGN.md section 5):

* HEARTBEAT ``custom_mode``: main mode in bits 16-23, sub mode in bits 24-31; armed is
  ``base_mode & MAV_MODE_FLAG_SAFETY_ARMED`` (128).
* ``MAV_CMD_DO_SET_MODE`` (176): param1 = base mode with ``MAV_MODE_FLAG_CUSTOM_MODE_ENABLED``
  (1), **param2 = main mode** (6 = OFFBOARD), param3 = sub mode. PX4 answers ACCEPTED or
  TEMPORARILY_REJECTED (e.g. no fresh offboard setpoint stream).
* ``MAV_CMD_COMPONENT_ARM_DISARM`` (400): param1 = 1 arm / 0 disarm, param2 = 21196 forces;
  a refused arm/disarm is TEMPORARILY_REJECTED.
* ``MAV_CMD_NAV_LAND`` (21): switch to AUTO.LAND at the current position.
* ``MAV_CMD_SET_MESSAGE_INTERVAL`` (511): param1 = message id, param2 = interval (us).
* Command protocol (mavlink.io "Command Protocol"): a command is resent when no COMMAND_ACK
  arrives in time, with ``confirmation`` incremented; IN_PROGRESS means keep waiting; the
  ACK names only the command id, so one command of each id may be in flight at a time.
"""
from __future__ import annotations

import ipaddress
import math
import re
from collections import OrderedDict, deque
from dataclasses import dataclass
from typing import Callable

from .mav import mavlink2 as _mav, mavutil as _mavutil

# --- MAVLink constants: pymavlink's (common.xml), under the names the bridge uses ------------------

MAV_CMD_NAV_LAND = _mav.MAV_CMD_NAV_LAND
MAV_CMD_DO_SET_MODE = _mav.MAV_CMD_DO_SET_MODE
MAV_CMD_DO_SET_SERVO = _mav.MAV_CMD_DO_SET_SERVO
MAV_CMD_DO_SET_ACTUATOR = _mav.MAV_CMD_DO_SET_ACTUATOR
MAV_CMD_COMPONENT_ARM_DISARM = _mav.MAV_CMD_COMPONENT_ARM_DISARM
MAV_CMD_SET_MESSAGE_INTERVAL = _mav.MAV_CMD_SET_MESSAGE_INTERVAL
MAV_CMD_REQUEST_MESSAGE = _mav.MAV_CMD_REQUEST_MESSAGE

#: the commands the bridge sends, by id -> name without MAV_CMD_
COMMAND_NAMES = {c: _mav.enums["MAV_CMD"][c].name.removeprefix("MAV_CMD_")
                 for c in (MAV_CMD_REQUEST_MESSAGE, MAV_CMD_NAV_LAND, MAV_CMD_DO_SET_MODE, MAV_CMD_DO_SET_SERVO,
                           MAV_CMD_DO_SET_ACTUATOR, MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_SET_MESSAGE_INTERVAL)}

MAV_RESULT_ACCEPTED = _mav.MAV_RESULT_ACCEPTED
MAV_RESULT_TEMPORARILY_REJECTED = _mav.MAV_RESULT_TEMPORARILY_REJECTED
MAV_RESULT_DENIED = _mav.MAV_RESULT_DENIED
MAV_RESULT_UNSUPPORTED = _mav.MAV_RESULT_UNSUPPORTED
MAV_RESULT_FAILED = _mav.MAV_RESULT_FAILED
MAV_RESULT_IN_PROGRESS = _mav.MAV_RESULT_IN_PROGRESS

#: MAV_RESULT names; CANCELLED (6) and UNSUPPORTED_MAV_FRAME (9) are common.xml's, newer than
#: pymavlink 2.4.50's
RESULT_NAMES = {6: "CANCELLED", 9: "UNSUPPORTED_MAV_FRAME"} | {
    v: e.name.removeprefix("MAV_RESULT_") for v, e in _mav.enums["MAV_RESULT"].items() if not e.name.endswith("ENUM_END")}

MAV_MODE_FLAG_SAFETY_ARMED = _mav.MAV_MODE_FLAG_SAFETY_ARMED
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = _mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
MAV_TYPE_GCS = _mav.MAV_TYPE_GCS
MAV_TYPE_ONBOARD_CONTROLLER = _mav.MAV_TYPE_ONBOARD_CONTROLLER
MAV_AUTOPILOT_PX4 = _mav.MAV_AUTOPILOT_PX4
MAV_AUTOPILOT_INVALID = _mav.MAV_AUTOPILOT_INVALID
MAV_STATE_ACTIVE = _mav.MAV_STATE_ACTIVE
MAV_COMP_ID_AUTOPILOT1 = _mav.MAV_COMP_ID_AUTOPILOT1
MAV_COMP_ID_ONBOARD_COMPUTER = _mav.MAV_COMP_ID_ONBOARD_COMPUTER

#: param2 of COMPONENT_ARM_DISARM that forces it (PX4 Commander; not in common.xml)
ARM_FORCE_MAGIC = 21196

# --- PX4 custom modes (px4_custom_mode.h): pymavlink's mavutil.PX4_CUSTOM_* -------------------------

PX4_MAIN_AUTO = _mavutil.PX4_CUSTOM_MAIN_MODE_AUTO
PX4_MAIN_OFFBOARD = _mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD
_MAIN_NAMES = {0: "UNKNOWN"} | {getattr(_mavutil, n): n.removeprefix("PX4_CUSTOM_MAIN_MODE_")
                                for n in dir(_mavutil) if n.startswith("PX4_CUSTOM_MAIN_MODE_")}
#: AUTO sub modes; PRECLAND (9) is PX4's but not in pymavlink 2.4.50's list
_AUTO_SUB_NAMES = {9: "PRECLAND"} | {getattr(_mavutil, n): n.removeprefix("PX4_CUSTOM_SUB_MODE_AUTO_")
                                     for n in dir(_mavutil) if n.startswith("PX4_CUSTOM_SUB_MODE_AUTO_")}


def decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    """(main_mode, sub_mode) of a PX4 HEARTBEAT ``custom_mode``: bits 16-23 and 24-31."""
    c = int(custom_mode) & 0xFFFFFFFF
    return (c >> 16) & 0xFF, (c >> 24) & 0xFF


def encode_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """Inverse of :func:`decode_custom_mode` (what PX4 puts in its HEARTBEAT)."""
    return ((int(main_mode) & 0xFF) << 16) | ((int(sub_mode) & 0xFF) << 24)


def px4_mode_name(main_mode: int, sub_mode: int = 0) -> str:
    """Human-readable PX4 mode, e.g. 'OFFBOARD', 'AUTO.LAND', 'UNKNOWN(9)'."""
    name = _MAIN_NAMES.get(main_mode, f"UNKNOWN({main_mode})")
    if main_mode == PX4_MAIN_AUTO:
        return f"AUTO.{_AUTO_SUB_NAMES.get(sub_mode, f'SUB{sub_mode}')}"
    return name


def result_name(result: int | None) -> str:
    return "NO_ACK" if result is None else RESULT_NAMES.get(int(result), f"RESULT({result})")


def command_name(command: int) -> str:
    return COMMAND_NAMES.get(int(command), f"CMD({command})")


# --- fcu_url --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class FcuUrl:
    """A parsed ``fcu_url``: how pymavlink should open the link to the flight controller."""

    kind: str              # 'udpin' | 'udpout' | 'tcp' | 'serial'
    host: str = ""         # udp/tcp
    port: int = 0          # udp/tcp
    device: str = ""       # serial
    baud: int = 0          # serial

    @property
    def pymavlink_device(self) -> str:
        """The ``device`` argument of ``mavutil.mavlink_connection`` (baud is separate)."""
        if self.kind == "serial":
            return self.device
        return f"{self.kind}:{self.host}:{self.port}"

    @property
    def is_loopback(self) -> bool:
        """True for a UDP/TCP link on this machine, i.e. a simulator (never a serial port)."""
        if self.kind == "serial":
            return False
        if self.host in ("localhost",):
            return True
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return False


_NET_RE = re.compile(r"^(udpin|udpout|tcp):([^:]+):(\d{1,5})$")


def parse_fcu_url(url: str) -> FcuUrl:
    """Parse ``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ``tcp:HOST:PORT`` or
    ``serial:/dev/DEVICE[:BAUD]`` (default baud 921600). ValueError names what is wrong."""
    if not isinstance(url, str) or not url:
        raise ValueError("fcu_url must be a non-empty string such as 'udpin:127.0.0.1:14540'")
    m = _NET_RE.match(url)
    if m:
        port = int(m.group(3))
        if not 1 <= port <= 65535:
            raise ValueError(f"fcu_url {url!r}: port must be in 1..65535")
        return FcuUrl(m.group(1), host=m.group(2), port=port)
    if url.startswith("serial:"):
        rest = url[len("serial:"):]
        device, baud = rest, 921600
        if ":" in rest:
            device, _, baud_s = rest.rpartition(":")
            if not baud_s.isdigit() or int(baud_s) <= 0:
                raise ValueError(f"fcu_url {url!r}: baud rate {baud_s!r} is not a positive integer")
            baud = int(baud_s)
        if not device.startswith("/"):
            raise ValueError(f"fcu_url {url!r}: serial device must be an absolute path (/dev/...)")
        return FcuUrl("serial", device=device, baud=baud)
    raise ValueError(f"fcu_url {url!r} not understood; use udpin:HOST:PORT, udpout:HOST:PORT, "
                     "tcp:HOST:PORT or serial:/dev/DEVICE:BAUD")


# --- link / heartbeat tracking --------------------------------------------------------------------

LINK_NEVER = "never"
LINK_UP = "up"
LINK_LOST = "lost"


@dataclass
class VehicleState:
    """What the vehicle's HEARTBEAT says."""

    armed: bool = False
    main_mode: int = 0
    sub_mode: int = 0
    system_status: int = 0
    autopilot: int = 0

    @property
    def mode_name(self) -> str:
        return px4_mode_name(self.main_mode, self.sub_mode)

    @property
    def in_offboard(self) -> bool:
        return self.main_mode == PX4_MAIN_OFFBOARD


class LinkMonitor:
    """Tracks the vehicle's HEARTBEAT: link up/lost and the decoded vehicle state.

    Only heartbeats from ``target_system``/``target_component`` count (a GCS or another
    companion on the same link is ignored). The link is lost when no heartbeat arrived for
    ``timeout_s``; it is found again with the next one. :meth:`on_heartbeat` and
    :meth:`update` return the transitions ('found', 'lost') that happened.
    """

    def __init__(self, timeout_s: float, target_system: int, target_component: int):
        if not timeout_s > 0:
            raise ValueError(f"link timeout must be > 0 s, got {timeout_s!r}")
        self.timeout_s = float(timeout_s)
        self.target_system = int(target_system)
        self.target_component = int(target_component)
        self.state = LINK_NEVER
        self.vehicle = VehicleState()
        self.last_heartbeat_t: float | None = None
        self.heartbeats = 0

    def on_heartbeat(self, t: float, sysid: int, compid: int, mav_type: int, autopilot: int,
                     base_mode: int, custom_mode: int, system_status: int) -> list[str]:
        if sysid != self.target_system or compid != self.target_component:
            return []
        if mav_type in (MAV_TYPE_GCS, MAV_TYPE_ONBOARD_CONTROLLER):
            return []
        main, sub = decode_custom_mode(custom_mode)
        self.vehicle = VehicleState(armed=bool(base_mode & MAV_MODE_FLAG_SAFETY_ARMED),
                                    main_mode=main, sub_mode=sub,
                                    system_status=int(system_status), autopilot=int(autopilot))
        self.last_heartbeat_t = float(t)
        self.heartbeats += 1
        if self.state != LINK_UP:
            self.state = LINK_UP
            return ["found"]
        return []

    def update(self, t: float) -> list[str]:
        if self.state == LINK_UP and t - self.last_heartbeat_t > self.timeout_s:
            self.state = LINK_LOST
            return ["lost"]
        return []

    @property
    def up(self) -> bool:
        return self.state == LINK_UP

    def silence_s(self, t: float) -> float:
        return math.inf if self.last_heartbeat_t is None else t - self.last_heartbeat_t


# --- commands and their acknowledgements ----------------------------------------------------------

@dataclass(eq=False)
class CommandRequest:
    """One COMMAND_LONG and what became of it."""

    command: int
    params: tuple
    reliable: bool = True
    label: str = ""
    on_done: Callable[["CommandRequest"], None] | None = None
    transmissions: int = 0
    state: str = "queued"            # queued | in_flight | done
    result: int | None = None        # last MAV_RESULT received (None: none yet)
    outcome: str = ""                # accepted | rejected | timeout | cancelled | sent
    detail: str = ""
    submitted_t: float = 0.0
    last_sent_t: float | None = None
    acked_t: float | None = None     # when the final COMMAND_ACK arrived
    retry_at: float | None = None    # earliest resend after TEMPORARILY_REJECTED
    #: resend after TEMPORARILY_REJECTED? An operator's arm refused by PX4's preflight checks
    #: is an answer, not a lost packet: resending it only repeats the refusal (and its STATUSTEXT)
    retry_rejected: bool = True
    first_sent_t: float | None = None

    def __post_init__(self):
        p = tuple(float(x) for x in self.params)
        if len(p) != 7:
            raise ValueError(f"a COMMAND_LONG has 7 params, got {len(p)}")
        self.params = p

    @property
    def name(self) -> str:
        return self.label or command_name(self.command)

    @property
    def ok(self) -> bool:
        return self.outcome in ("accepted", "sent")


@dataclass(frozen=True)
class Transmission:
    """A COMMAND_LONG to put on the wire now."""

    request: CommandRequest
    confirmation: int


class CommandTracker:
    """COMMAND_LONG delivery with bounded retries (the MAVLink command protocol).

    * reliable commands: one in flight per command id (others queue); no ACK within
      ``ack_timeout_s`` -> resend with ``confirmation`` + 1; TEMPORARILY_REJECTED -> resend
      after ``ack_timeout_s``; IN_PROGRESS -> wait up to ``in_progress_timeout_s``; any other
      result ends the request (DENIED, UNSUPPORTED, FAILED are final: resending cannot help).
      At most ``max_transmissions`` transmissions in all, then the outcome is 'timeout'
      (never acknowledged) or 'rejected' (last answer a rejection).
    * unreliable commands (fire and forget, e.g. the fold servo stream, where the next
      command supersedes a lost one): sent once, outcome 'sent'; a later ACK is recorded
      in :attr:`last_acks` but never triggers a resend.

    :attr:`last_acks` keeps the newest (result, t) per command for the status topic.
    """

    def __init__(self, ack_timeout_s: float = 0.5, max_transmissions: int = 4,
                 in_progress_timeout_s: float = 5.0):
        if not ack_timeout_s > 0 or max_transmissions < 1:
            raise ValueError("ack_timeout_s must be > 0 and max_transmissions >= 1")
        self.ack_timeout_s = float(ack_timeout_s)
        self.max_transmissions = int(max_transmissions)
        self.in_progress_timeout_s = float(in_progress_timeout_s)
        self._queues: dict[int, deque[CommandRequest]] = {}
        self._in_flight: dict[int, CommandRequest] = {}
        self.last_acks: OrderedDict[int, tuple[int, float]] = OrderedDict()
        self.history: deque[CommandRequest] = deque(maxlen=32)

    # submission -----------------------------------------------------------------------------------
    def submit(self, request: CommandRequest, t: float) -> CommandRequest:
        request.submitted_t = float(t)
        if request.reliable:
            self._queues.setdefault(request.command, deque()).append(request)
        else:
            request.state = "unreliable"
            self._queues.setdefault(-1, deque()).append(request)
        return request

    def pending(self) -> list[CommandRequest]:
        out = list(self._in_flight.values())
        for q in self._queues.values():
            out.extend(q)
        return out

    # acknowledgements -----------------------------------------------------------------------------
    def on_ack(self, t: float, command: int, result: int) -> list[CommandRequest]:
        """Handle a COMMAND_ACK; returns the requests it finished."""
        command, result = int(command), int(result)
        self.last_acks[command] = (result, float(t))
        self.last_acks.move_to_end(command)
        while len(self.last_acks) > 16:
            self.last_acks.popitem(last=False)
        req = self._in_flight.get(command)
        if req is None:
            return []
        req.result = result
        req.acked_t = float(t)
        if result == MAV_RESULT_ACCEPTED:
            return [self._finish(req, "accepted")]
        if result == MAV_RESULT_IN_PROGRESS:
            req.retry_at = None
            return []
        if result == MAV_RESULT_TEMPORARILY_REJECTED:
            if not req.retry_rejected:
                return [self._finish(req, "rejected", "TEMPORARILY_REJECTED")]
            if req.transmissions >= self.max_transmissions:
                return [self._finish(req, "rejected", "TEMPORARILY_REJECTED after "
                                     f"{req.transmissions} transmissions")]
            req.retry_at = float(t) + self.ack_timeout_s
            return []
        return [self._finish(req, "rejected", result_name(result))]

    # time -----------------------------------------------------------------------------------------
    def poll(self, t: float) -> tuple[list[Transmission], list[CommandRequest]]:
        """What to (re)send now, and the requests that finished by timeout."""
        send: list[Transmission] = []
        done: list[CommandRequest] = []
        # fire-and-forget commands go out at once
        q = self._queues.get(-1)
        while q:
            req = q.popleft()
            req.transmissions = 1
            req.last_sent_t = float(t)
            send.append(Transmission(req, 0))
            done.append(self._finish(req, "sent"))
        for command, req in list(self._in_flight.items()):
            if req.retry_at is not None:                       # after TEMPORARILY_REJECTED
                if t >= req.retry_at:
                    send.append(self._transmit(req, t))
                continue
            waited = t - req.last_sent_t
            limit = self.in_progress_timeout_s if req.result == MAV_RESULT_IN_PROGRESS else self.ack_timeout_s
            if waited < limit:
                continue
            if req.transmissions >= self.max_transmissions or req.result == MAV_RESULT_IN_PROGRESS:
                outcome = "rejected" if req.result == MAV_RESULT_TEMPORARILY_REJECTED else "timeout"
                done.append(self._finish(req, outcome, f"no ACK after {req.transmissions} transmissions"
                                         if outcome == "timeout" else "TEMPORARILY_REJECTED"))
            else:
                send.append(self._transmit(req, t))
        for command, queue in self._queues.items():
            if command == -1 or command in self._in_flight or not queue:
                continue
            req = queue.popleft()
            req.state = "in_flight"
            self._in_flight[command] = req
            send.append(self._transmit(req, t))
        return send, done

    def preempt(self, command: int, reason: str) -> list[CommandRequest]:
        """Abandon every queued and in-flight request of ``command`` (a kill must not wait
        behind an arm that is still retrying)."""
        done = [self._finish(r, "cancelled", reason) for r in self.pending()
                if r.reliable and r.command == command]
        return done

    def cancel_all(self, reason: str) -> list[CommandRequest]:
        """Abandon every queued and in-flight request (e.g. the link is lost)."""
        done = [self._finish(r, "cancelled", reason) for r in self.pending()]
        self._queues.clear()
        self._in_flight.clear()
        return done

    # internals ------------------------------------------------------------------------------------
    def _transmit(self, req: CommandRequest, t: float) -> Transmission:
        confirmation = min(req.transmissions, 255)
        if req.first_sent_t is None:
            req.first_sent_t = float(t)
        req.transmissions += 1
        req.last_sent_t = float(t)
        req.retry_at = None
        return Transmission(req, confirmation)

    def _finish(self, req: CommandRequest, outcome: str, detail: str = "") -> CommandRequest:
        req.state = "done"
        req.outcome = outcome
        req.detail = detail
        if self._in_flight.get(req.command) is req:
            del self._in_flight[req.command]
        else:
            q = self._queues.get(req.command if req.reliable else -1)
            if q and req in q:
                q.remove(req)
        self.history.append(req)
        if req.on_done is not None:
            req.on_done(req)
        return req


# --- STATUSTEXT ------------------------------------------------------------------------------------

MAV_SEVERITY_CRITICAL = _mav.MAV_SEVERITY_CRITICAL
MAV_SEVERITY_ERROR = _mav.MAV_SEVERITY_ERROR
MAV_SEVERITY_WARNING = _mav.MAV_SEVERITY_WARNING
MAV_SEVERITY_INFO = _mav.MAV_SEVERITY_INFO
#: MAV_SEVERITY value -> name without the prefix (EMERGENCY .. DEBUG)
SEVERITY_NAMES = {v: e.name.removeprefix("MAV_SEVERITY_") for v, e in _mav.enums["MAV_SEVERITY"].items()
                  if not e.name.endswith("ENUM_END")}
STATUSTEXT_CHUNK = 50                   # STATUSTEXT.text is char[50]


def severity_name(severity: int) -> str:
    return SEVERITY_NAMES.get(int(severity), f"SEVERITY({severity})")


@dataclass
class StatusText:
    t: float                 # when the (last chunk of the) message arrived
    severity: int
    text: str
    complete: bool = True    # False: a chunked message whose last chunk never came


class StatusTextAssembler:
    """STATUSTEXT -> whole messages (MAVLink 2 ``id`` / ``chunk_seq`` reassembly).

    common.xml: ``id`` 0 is a message of one chunk; otherwise the chunks of one message
    share ``id``, count ``chunk_seq`` from 0, and the chunk whose text has a NUL (fewer than
    50 characters after decoding) is the last. A message whose last chunk does not come
    within ``timeout_s`` is given out as far as it got (``complete`` False), so a lost chunk
    never hides a preflight failure.
    """

    def __init__(self, timeout_s: float = 1.0):
        self.timeout_s = float(timeout_s)
        self._partial: dict[int, tuple[float, int, dict[int, str]]] = {}

    def on_statustext(self, t: float, severity: int, text, msg_id: int = 0, chunk_seq: int = 0) -> list[StatusText]:
        if isinstance(text, (bytes, bytearray)):
            text = bytes(text).split(b"\0", 1)[0].decode("utf-8", errors="replace")
        text = str(text).split("\0", 1)[0]
        out = self.flush(t)
        msg_id, chunk_seq = int(msg_id or 0), int(chunk_seq or 0)
        if msg_id == 0:
            return out + [StatusText(float(t), int(severity), text)]
        t0, sev, chunks = self._partial.get(msg_id, (float(t), int(severity), {}))
        chunks[chunk_seq] = text
        if len(text) < STATUSTEXT_CHUNK:                  # the last chunk
            self._partial.pop(msg_id, None)
            seqs = sorted(chunks)
            whole = seqs == list(range(len(seqs)))
            return out + [StatusText(float(t), sev, "".join(chunks[k] for k in seqs), whole)]
        self._partial[msg_id] = (t0, sev, chunks)
        return out

    def flush(self, t: float) -> list[StatusText]:
        """Chunked messages overdue for their last chunk, as far as they got."""
        out = []
        for msg_id, (t0, sev, chunks) in list(self._partial.items()):
            if t - t0 > self.timeout_s:
                del self._partial[msg_id]
                out.append(StatusText(float(t), sev, "".join(chunks[k] for k in sorted(chunks)), False))
        return out


# --- the offboard sequence ------------------------------------------------------------------------

def set_mode_offboard() -> tuple:
    """DO_SET_MODE params for OFFBOARD: (1 = custom mode enabled, 6 = main mode, 0, ...)."""
    return (float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(PX4_MAIN_OFFBOARD), 0.0, 0.0, 0.0, 0.0, 0.0)


def arm_disarm(arm: bool, force: bool = False) -> tuple:
    """COMPONENT_ARM_DISARM params; ``force`` puts PX4's magic 21196 in param2 (a disarm that
    PX4 honours in the air too: Commander skips its checks, the motors stop at once)."""
    return (1.0 if arm else 0.0, float(ARM_FORCE_MAGIC) if force else 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def nav_land() -> tuple:
    """NAV_LAND at the current position and heading (NaN = keep current, as PX4 reads it)."""
    nan = float("nan")
    return (0.0, 0.0, 0.0, nan, nan, nan, nan)


def message_interval(msg_id: int, rate_hz: float) -> tuple:
    """SET_MESSAGE_INTERVAL params: interval in us (-1 disables the stream)."""
    interval = -1.0 if rate_hz <= 0 else 1e6 / float(rate_hz)
    return (float(msg_id), interval, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass
class OperatorRequest:
    """An operator's request (arm, disarm, offboard, land) and its final answer."""

    kind: str
    t: float
    on_done: Callable[["OperatorRequest"], None] | None = None
    done: bool = False
    success: bool = False
    message: str = ""
    command: CommandRequest | None = None

    def finish(self, success: bool, message: str) -> None:
        if self.done:
            return
        self.done, self.success, self.message = True, bool(success), message
        if self.on_done is not None:
            self.on_done(self)


OPERATOR_KINDS = ("arm", "disarm", "offboard", "land", "kill")


@dataclass
class OffboardConfig:
    pre_stream_s: float = 1.0           # stream this long before asking for OFFBOARD
    request_timeout_s: float = 5.0      # give up an offboard request without a stream
    setpoint_timeout_s: float = 0.5     # in OFFBOARD without a setpoint this long -> land
    auto_arm: bool = False              # simulation only: enter OFFBOARD and arm once, by itself

    def __post_init__(self):
        if not self.pre_stream_s >= 1.0:
            raise ValueError("pre_stream_s must be >= 1 s: PX4 needs the setpoint stream before "
                             "it accepts OFFBOARD")
        if not self.request_timeout_s > self.pre_stream_s:
            raise ValueError("request_timeout_s must exceed pre_stream_s")
        if not 0.0 < self.setpoint_timeout_s < 1.0:
            raise ValueError("setpoint_timeout_s must be in (0, 1) s: below PX4's COM_OF_LOSS_T "
                             "(1 s), or PX4's own failsafe acts first")


class OffboardManager:
    """PX4's offboard rules as a state machine with explicit inputs and outputs.

    Inputs per :meth:`update`: time, link up?, the vehicle's heartbeat state, whether a fresh
    setpoint exists (the bridge never forwards a stale or non-finite one) and its age.
    Operator requests come through :meth:`request`. Output: the commands to submit to the
    :class:`CommandTracker`, and :attr:`streaming` (send setpoints this tick?).

    Rules:

    * stream only with the link up and a fresh setpoint; the stream start time resets
      whenever the stream stops;
    * OFFBOARD (DO_SET_MODE 1, 6) is only requested after ``pre_stream_s`` of continuous
      stream; an offboard request waits for that up to ``request_timeout_s``;
    * arming, disarming, offboard and land are operator decisions; ``auto_arm`` (allowed in
      simulation only, checked by the node) enters OFFBOARD and arms exactly once per run;
    * in OFFBOARD, setpoints missing for ``setpoint_timeout_s`` -> NAV_LAND, once per
      OFFBOARD episode (PX4's COM_OF_LOSS_T failsafe is the backstop);
    * link lost -> stop streaming, abandon pending requests; link back -> nothing automatic:
      never re-enter OFFBOARD by itself;
    * PX4 leaves OFFBOARD unasked after having been armed in it (its HEARTBEAT shows another
      mode and no LAND, DISARM or KILL of the bridge was accepted or is awaiting its ACK:
      a failsafe, or an RC/GCS mode switch), or the link is lost while PX4 was armed in
      OFFBOARD -> :attr:`failsafe` names why and the stream stays off until the operator asks
      for OFFBOARD again (a failed request puts the stop back). On PX4 v1.14+ the offboard-loss
      fallback clears as soon as the offboard signal is back (``failsafe.cpp``
      ``checkModeFallback`` registers it with the default ``ClearCondition::WhenConditionClears``
      and the user intended mode stays OFFBOARD, ``framework.cpp``), so a resumed stream would
      put PX4 back in OFFBOARD by itself -- after a touchdown, into a take-off. Disarmed there is
      no failsafe to keep (``getSelectedAction``: no action while disarmed): the stream before
      arming, which PX4 needs before it accepts OFFBOARD, is untouched.
    """

    def __init__(self, config: OffboardConfig):
        self.cfg = config
        self.stream_since: float | None = None
        self.streaming = False
        self.offboard_believed = False
        self._offboard_ack_t: float | None = None
        self._hb_t: float | None = None
        self.land_sent = False
        self.auto_done = False
        self.requests: list[OperatorRequest] = []
        self.events: deque[tuple[float, str]] = deque(maxlen=32)
        #: why arming must wait (set by the bridge each tick; None = it need not): an arm
        #: request is refused with it, and auto_arm waits
        self.arm_blocker: str | None = None
        #: the reason PX4 gave for refusing a command (its STATUSTEXT before the ACK), set
        #: by the bridge: (command) -> text or None
        self.reason_for: Callable[[CommandRequest], str | None] | None = None
        #: after a kill the stream stays off until the operator asks for OFFBOARD or arming again
        self.killed = False
        #: why the stream is stopped after PX4 left OFFBOARD unasked (None: it is not); only an
        #: operator's OFFBOARD request lifts it
        self.failsafe: str | None = None
        self._auto_wait_logged: tuple[str, float] | None = None   # (blocker kind, t) last logged
        self._armed_in_offboard = False           # PX4 armed in OFFBOARD at the newest belief
        self._leave_cmds: list[CommandRequest] = []   # LAND / DISARM / KILL sent since entering OFFBOARD
        self._lifted: tuple[OperatorRequest, str] | None = None   # (the OFFBOARD request, the stop it lifted)
        self._submit: list[CommandRequest] = []

    # operator ----------------------------------------------------------------------------------
    def request(self, kind: str, t: float, on_done=None) -> OperatorRequest:
        if kind not in OPERATOR_KINDS:
            raise ValueError(f"unknown operator request {kind!r}; use one of {OPERATOR_KINDS}")
        req = OperatorRequest(kind, float(t), on_done)
        if kind == "kill":
            # everything else the operator asked for is void; no automatic arming after a kill
            for other in self.requests:
                other.finish(False, "superseded by KILL")
            self.requests = []
            self.auto_done = True
        elif kind in ("offboard", "arm"):
            self.killed = False
        self.requests.append(req)
        return req

    def stream_duration(self, t: float) -> float:
        return 0.0 if self.stream_since is None else t - self.stream_since

    # main step ----------------------------------------------------------------------------------
    def update(self, t: float, link_up: bool, vehicle: VehicleState, heartbeat_t: float | None,
               setpoint_fresh: bool, setpoint_age_s: float) -> list[CommandRequest]:
        self._submit = []
        streaming = bool(link_up and setpoint_fresh and not self.killed and self.failsafe is None)
        if streaming and self.stream_since is None:
            self.stream_since = float(t)
        elif not streaming:
            self.stream_since = None
        self.streaming = streaming

        # what mode is the vehicle in: the newest of heartbeat and our accepted DO_SET_MODE
        if heartbeat_t is not None and heartbeat_t != self._hb_t:
            self._hb_t = heartbeat_t
            if self._offboard_ack_t is None or heartbeat_t >= self._offboard_ack_t:
                self.offboard_believed = vehicle.in_offboard
        if not link_up:
            self.offboard_believed = False
        if not self.offboard_believed:
            self.land_sent = False
        self._watch_offboard_exit(t, link_up, vehicle)

        for req in list(self.requests):
            if not req.done:
                self._advance(req, t, link_up)
        self.requests = [r for r in self.requests if not r.done]
        self._check_lifted(t)

        if (self.cfg.auto_arm and not self.auto_done and link_up and self.arm_blocker is not None
                and self.stream_duration(t) >= self.cfg.pre_stream_s):
            self._log_auto_arm_wait(t)
        if (self.cfg.auto_arm and not self.auto_done and link_up and self.arm_blocker is None
                and self.stream_duration(t) >= self.cfg.pre_stream_s):
            self.auto_done = True
            self._log(t, "auto_arm: requesting OFFBOARD and arming (simulation)")
            self.request("offboard", t, on_done=self._auto_arm_after_offboard)
            self._advance(self.requests[-1], t, link_up)

        if (self.offboard_believed and vehicle.armed and not self.land_sent
                and (setpoint_age_s > self.cfg.setpoint_timeout_s or self.failsafe is not None)):
            self.land_sent = True
            why = (f"setpoints missing for {setpoint_age_s:.2f} s" if self.failsafe is None
                   else "no setpoint stream (stopped after a failsafe)")
            self._log(t, f"{why} in OFFBOARD: commanding LAND")
            cmd = CommandRequest(MAV_CMD_NAV_LAND, nav_land(), label="LAND (setpoint loss)")
            self._leave_cmds.append(cmd)
            self._submit.append(cmd)
        return self._submit

    #: auto_arm waiting on a blocker: logged when its kind changes, else at most this often
    AUTO_ARM_WAIT_LOG_S = 10.0

    def _log_auto_arm_wait(self, t: float) -> None:
        """auto_arm is ready but arming must wait: say why (the kind of blocker -- the text before
        its first ':' -- when it changes, the whole reason again every AUTO_ARM_WAIT_LOG_S)."""
        kind = self.arm_blocker.split(":", 1)[0]
        last = self._auto_wait_logged
        if last is None or last[0] != kind or t - last[1] >= self.AUTO_ARM_WAIT_LOG_S:
            self._auto_wait_logged = (kind, t)
            self._log(t, f"auto_arm: waiting to arm: {self.arm_blocker}")

    def on_link_lost(self, t: float) -> None:
        self.stream_since = None
        self.streaming = False
        if self._armed_in_offboard and not self._leave_accepted():
            self._stop(t, "the link to PX4 was lost while it was armed in OFFBOARD (PX4 flies its "
                          "offboard-loss failsafe)")
        self._armed_in_offboard = False
        self.offboard_believed = False
        for req in self.requests:
            req.finish(False, "link to the flight controller lost")
        self.requests = []
        self._log(t, "link lost: setpoint stream stopped, requests abandoned")

    # PX4 leaving OFFBOARD ---------------------------------------------------------------------------
    def _leave_accepted(self) -> bool:
        return any(c.outcome == "accepted" for c in self._leave_cmds)

    def _watch_offboard_exit(self, t: float, link_up: bool, vehicle: VehicleState) -> None:
        """PX4 left OFFBOARD while armed: asked (a LAND, DISARM or KILL of the bridge accepted),
        still open (one awaiting its ACK: decide at the ACK) or unasked (stop the stream)."""
        if self.offboard_believed:
            if not self._armed_in_offboard and vehicle.armed:
                self._leave_cmds = [c for c in self._leave_cmds if c.state != "done"]   # a new episode
            self._armed_in_offboard = vehicle.armed
            return
        if not (self._armed_in_offboard and link_up):
            return
        if self._leave_accepted():
            self._armed_in_offboard = False
            self._leave_cmds = []
        elif not any(c.state != "done" for c in self._leave_cmds):
            self._armed_in_offboard = False
            self._stop(t, f"PX4 left OFFBOARD for {vehicle.mode_name} ({'armed' if vehicle.armed else 'disarmed'}) "
                          "without the bridge asking (a failsafe, or an RC/GCS mode switch)")

    def _stop(self, t: float, why: str) -> None:
        self.failsafe = (f"{why}: setpoint stream stopped so that PX4 keeps its failsafe (v1.14+ would "
                         "return to OFFBOARD on the resumed stream); it resumes only when the operator "
                         "asks for OFFBOARD (/morpho/px4/offboard)")
        self.streaming = False
        self.stream_since = None
        self._log(t, f"offboard failsafe: {why}: setpoint stream stopped until the operator asks for OFFBOARD")

    def _check_lifted(self, t: float) -> None:
        """An OFFBOARD request that lifted the stop has ended: a failed one puts the stop back
        (unless PX4 is in OFFBOARD anyway)."""
        if self._lifted is None or not self._lifted[0].done:
            return
        req, why = self._lifted
        self._lifted = None
        if not req.success and not self.offboard_believed:
            self.failsafe = why
            self.streaming = False
            self.stream_since = None
            self._log(t, f"OFFBOARD request failed ({req.message}): setpoint stream stopped again")

    # internals -----------------------------------------------------------------------------------
    def _auto_arm_after_offboard(self, req: OperatorRequest) -> None:
        if req.success:
            self.request("arm", req.t)

    def _advance(self, req: OperatorRequest, t: float, link_up: bool) -> None:
        if req.command is not None:
            return                      # waiting for its COMMAND_ACK
        if not link_up:
            req.finish(False, "no link to the flight controller")
            return
        if req.kind == "offboard":
            if self.failsafe is not None:
                # the operator asks for OFFBOARD again: the stream may resume (pre-stream, DO_SET_MODE)
                self._lifted = (req, self.failsafe)
                self.failsafe = None
                self._log(t, "offboard: operator request: setpoint stream allowed again after the failsafe")
            if self.stream_duration(t) >= self.cfg.pre_stream_s:
                self._command(req, MAV_CMD_DO_SET_MODE, set_mode_offboard(), t)
            elif t - req.t > self.cfg.request_timeout_s:
                req.finish(False, f"no fresh setpoint stream for {self.cfg.pre_stream_s:.1f} s "
                                  f"within {self.cfg.request_timeout_s:.1f} s: PX4 would refuse OFFBOARD")
        elif req.kind == "arm":
            if self.arm_blocker is not None:
                req.finish(False, f"not arming: {self.arm_blocker}")
                self._log(t, f"arm refused: {self.arm_blocker}")
                return
            self._command(req, MAV_CMD_COMPONENT_ARM_DISARM, arm_disarm(True), t)
        elif req.kind == "disarm":
            self._command(req, MAV_CMD_COMPONENT_ARM_DISARM, arm_disarm(False), t)
        elif req.kind == "land":
            self._command(req, MAV_CMD_NAV_LAND, nav_land(), t)
        elif req.kind == "kill":
            # the stream stops at once, not at the ACK: the setpoints are what keeps PX4 in OFFBOARD
            self.killed = True
            self.streaming = False
            self.stream_since = None
            self._log(t, "KILL: forced disarm (21196), setpoint stream stopped")
            self._command(req, MAV_CMD_COMPONENT_ARM_DISARM, arm_disarm(False, force=True), t)

    def _command(self, req: OperatorRequest, command: int, params: tuple, t: float) -> None:
        def done(cmd: CommandRequest, req=req) -> None:
            if cmd.outcome == "accepted":
                if cmd.command == MAV_CMD_DO_SET_MODE:
                    self.offboard_believed = True
                    self._offboard_ack_t = cmd.acked_t
                self._log(cmd.last_sent_t or t, f"{req.kind}: ACCEPTED")
                req.finish(True, f"{cmd.name}: ACCEPTED")
            else:
                why = self.reason_for(cmd) if (self.reason_for and cmd.outcome == "rejected") else None
                if why:
                    msg = f"{cmd.name}: rejected by PX4: {why} ({cmd.detail or result_name(cmd.result)})"
                else:
                    msg = f"{cmd.name}: {cmd.outcome} ({cmd.detail or result_name(cmd.result)})"
                self._log(cmd.last_sent_t or t, f"{req.kind}: {msg}")
                req.finish(False, msg)

        # an operator's command refused by PX4 is answered at once (retry_rejected False):
        # only a kill keeps insisting, since nothing is lost by resending it
        req.command = CommandRequest(command, params, label=req.kind.upper(), on_done=done,
                                     retry_rejected=req.kind == "kill")
        if req.kind in ("land", "disarm", "kill"):      # commands that take PX4 out of OFFBOARD
            self._leave_cmds.append(req.command)
        self._submit.append(req.command)

    def _log(self, t: float, text: str) -> None:
        self.events.append((float(t), text))
