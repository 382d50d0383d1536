"""A serial (UART) MAVLink link on simulated time: what a 921600-baud companion link does to the traffic.

Pure (no sockets, no rclpy, no clock of its own): the caller offers frames with their simulated
time and takes back the frames that have been delivered by a given time. docs/serial-link.md
has the model, its sources and its limits; in short:

* **Wire budget**: 8N1 framing puts 10 bits on the wire per byte, so ``baud / 10`` bytes/s
  (921600 baud -> 92,160 B/s) in each direction (a UART is full duplex).
* **Serialization**: each direction is one FIFO transmitter: a frame offered at ``t`` starts
  when the wire is free and is delivered when its last byte is out,
  ``max(t, busy_until) + bytes / (baud / 10)``.
* **Transmit buffer**: a frame that does not fit in the bytes left in the buffer is dropped
  whole and counted, as PX4's ``Mavlink::send_start()`` does when ``length > get_free_tx_buf()``
  (``tx_buffer_overruns``; PX4-Autopilot ``src/modules/mavlink/mavlink_main.cpp``).
* **PX4's stream-rate scaling** (the vehicle's side only; :class:`Px4StreamScheduler`): PX4's
  mavlink module sizes its streams against its data rate ``_datarate`` = ``MAV_x_RATE`` [B/s],
  or ``baud / 20`` when that is 0 ("use 1/2 of bandwidth by default", ``Mavlink::task_main``),
  and ``Mavlink::update_rate_mult()`` scales every stream that is not constant-rate by
  ``(_datarate - const_rate) / rate``, capped at 1 without flow control and constrained to
  [0.05, 1]; ``MavlinkStream::update()`` then sends a stream when
  ``dt > interval / rate_mult - (main_loop_delay / 10) * 3`` (``mavlink_stream.cpp``). Only
  HEARTBEAT is constant-rate among the streams simulated here.
* **Counts**: bytes and frames per message id and direction (the MAVLink 2 frame as packed,
  so with trailing-zero truncation), drops, messages PX4 withheld by the scaling, latency.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

__all__ = ["LinkSpec", "parse_link_spec", "LINK_HELP", "wire_bytes_per_s", "px4_datarate", "main_loop_delay_us",
           "px4_rate_mult", "Serializer", "Px4StreamScheduler", "UartLink", "MAVLINK2_NON_PAYLOAD_BYTES"]

#: MAVLink 2: 10 header bytes + 2 checksum bytes (MAVLINK_NUM_NON_PAYLOAD_BYTES, unsigned frames)
MAVLINK2_NON_PAYLOAD_BYTES = 12
#: the baud rates PX4's Mavlink::mavlink_open_uart() accepts (others: "Unsupported baudrate")
PX4_BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1000000, 1500000, 2000000,
             3000000)
MAX_DATA_RATE = 10_000_000            # mavlink_main.cpp: max data rate in bytes/s
MAIN_LOOP_DELAY_US = 10_000           # mavlink_main.cpp MAIN_LOOP_DELAY: 100 Hz @ 1000 bytes/s
MAVLINK_MIN_INTERVAL_US = 1500        # mavlink_main.h: the main loop at most at ~667 Hz ...
MAVLINK_MAX_INTERVAL_US = 10_000      # ... and at least at 100 Hz
RATE_MULT_MIN = 0.05                  # update_rate_mult(): "never drops below 5%"
#: default transmit buffers [bytes]. Vehicle: a NuttX UART TX buffer (CONFIG_UARTn_TXBUFSIZE;
#: 1500 on common telemetry ports, board-dependent). Companion: Linux serial_core's
#: UART_XMIT_SIZE (one 4 KiB page); a blocking write there would wait, the model drops and counts.
TX_BUFFER_DOWN = 1500
TX_BUFFER_UP = 4096

LINK_HELP = ("udp (no link model: today's loopback UDP) | serial:BAUD[:RATE] (a UART at BAUD, 8N1, e.g. "
             "serial:921600; RATE = PX4's MAV_x_RATE in B/s, 0 or absent = baud/20 as PX4)")


@dataclass(frozen=True)
class LinkSpec:
    kind: str                         # udp | serial
    baud: int = 0
    mav_rate: int = 0                 # MAV_x_RATE [B/s]; 0 = PX4's default, baud / 20

    @property
    def text(self) -> str:
        if self.kind == "udp":
            return "udp"
        return f"serial:{self.baud}" + (f":{self.mav_rate}" if self.mav_rate else "")


def parse_link_spec(text: str) -> LinkSpec:
    """``udp`` | ``serial:BAUD`` | ``serial:BAUD:RATE``; ValueError naming what is wrong."""
    s = str(text).strip()
    if s == "udp":
        return LinkSpec("udp")
    parts = s.split(":")
    if parts[0] != "serial" or len(parts) not in (2, 3):
        raise ValueError(f"link {text!r}: expected {LINK_HELP}")
    try:
        baud = int(parts[1])
    except ValueError:
        raise ValueError(f"link {text!r}: baud rate {parts[1]!r} is not an integer") from None
    if baud not in PX4_BAUDS:
        raise ValueError(f"link {text!r}: baud rate {baud} is not one PX4 opens a UART at "
                         f"({', '.join(map(str, PX4_BAUDS))})")
    rate = 0
    if len(parts) == 3:
        try:
            rate = int(parts[2])
        except ValueError:
            raise ValueError(f"link {text!r}: MAV_x_RATE {parts[2]!r} is not an integer [B/s]") from None
        if not 0 <= rate <= MAX_DATA_RATE:
            raise ValueError(f"link {text!r}: MAV_x_RATE {rate} B/s is outside 0..{MAX_DATA_RATE}")
    return LinkSpec("serial", baud, rate)


def wire_bytes_per_s(baud: int) -> float:
    """8N1: a start bit, 8 data bits and a stop bit per byte."""
    return baud / 10.0


def px4_datarate(baud: int, mav_rate: int = 0) -> int:
    """PX4's ``_datarate`` [B/s] for a serial instance: MAV_x_RATE, or ``_baudrate / 20`` (an int
    division in C) when 0, at most MAX_DATA_RATE."""
    rate = int(mav_rate) if mav_rate else int(baud) // 20
    return min(rate, MAX_DATA_RATE)


def main_loop_delay_us(datarate: int) -> int:
    """``_main_loop_delay = (MAIN_LOOP_DELAY * 1000) / _datarate``, held in [1500, 10000] us."""
    d = (MAIN_LOOP_DELAY_US * 1000) // int(datarate)
    return min(max(d, MAVLINK_MIN_INTERVAL_US), MAVLINK_MAX_INTERVAL_US)


def px4_rate_mult(streams, datarate: float, flow_control: bool = False) -> float:
    """``Mavlink::update_rate_mult()`` without ULog streaming, bulk transfers or radio feedback.
    ``streams``: (size_bytes, interval_s, const_rate) per stream; an interval that is not a
    positive finite number contributes nothing (PX4: ``get_interval() > 0 ? ... : 0``)."""
    const_rate = rate = 0.0
    for size, interval_s, const in streams:
        if not (math.isfinite(interval_s) and interval_s > 0.0):
            continue
        bps = size / interval_s
        if const:
            const_rate += bps
        else:
            rate += bps
    mult = 1.0
    if rate > 0.0:
        mult = (float(datarate) - const_rate) / rate
    if not flow_control:
        mult = min(1.0, mult)
    return min(max(mult, RATE_MULT_MIN), 1.0)


class Serializer:
    """One direction of the UART: a FIFO transmitter at ``bytes_per_s`` with a ``capacity``-byte
    buffer. Times are simulated seconds."""

    def __init__(self, bytes_per_s: float, capacity: int):
        if not (math.isfinite(bytes_per_s) and bytes_per_s > 0.0):
            raise ValueError(f"bytes_per_s must be positive, got {bytes_per_s!r}")
        if int(capacity) < 1:
            raise ValueError(f"capacity must be at least one byte, got {capacity!r}")
        self.bytes_per_s = float(bytes_per_s)
        self.capacity = int(capacity)
        self.busy_until = -math.inf
        self._queue: deque = deque()          # (deliver_t, payload), FIFO = delivery order
        self.t0: float | None = None
        self.t_last = 0.0
        self.frames = self.bytes = 0
        self.dropped = self.dropped_bytes = 0
        self.max_fill = 0
        self.latency_max_s = 0.0
        self._latency_sum = 0.0
        self.by_id: dict[int, list[int]] = {}       # msg id -> [frames, bytes, dropped]

    def fill(self, t: float) -> int:
        """Bytes not yet on the wire at ``t`` (FIFO, so the backlog is the busy time left)."""
        if self.busy_until <= t:
            return 0
        return max(0, math.ceil((self.busy_until - t) * self.bytes_per_s - 1e-6))

    def offer(self, t: float, nbytes: int, payload=None, msg_id: int = -1) -> float | None:
        """Queue a frame of ``nbytes`` at ``t``: its delivery time, or None when it did not fit
        in the buffer (dropped whole, counted)."""
        nbytes = int(nbytes)
        if self.t0 is None:
            self.t0 = t
        self.t_last = max(self.t_last, t)
        row = self.by_id.setdefault(int(msg_id), [0, 0, 0])
        fill = self.fill(t)
        if nbytes > self.capacity - fill:
            self.dropped += 1
            self.dropped_bytes += nbytes
            row[2] += 1
            return None
        start = max(t, self.busy_until)
        done = start + nbytes / self.bytes_per_s
        self.busy_until = done
        self._queue.append((done, payload))
        self.frames += 1
        self.bytes += nbytes
        row[0] += 1
        row[1] += nbytes
        self.max_fill = max(self.max_fill, fill + nbytes)
        self._latency_sum += done - t
        self.latency_max_s = max(self.latency_max_s, done - t)
        return done

    def deliver(self, t: float) -> list:
        """(deliver_t, payload) of every frame whose last byte is out by ``t``, in order."""
        q, out = self._queue, []
        while q and q[0][0] <= t + 1e-12:
            out.append(q.popleft())
        self.t_last = max(self.t_last, t)
        return out

    @property
    def pending(self) -> int:
        return len(self._queue)

    def summary(self, names=None) -> dict:
        span = self.t_last - self.t0 if self.t0 is not None else 0.0
        bps = self.bytes / span if span > 0.0 else math.nan
        name = names or (lambda i: str(i))
        return {"bytes": self.bytes, "frames": self.frames, "bytes_per_s": bps,
                "wire_bytes_per_s": self.bytes_per_s, "pct_of_wire": 100.0 * bps / self.bytes_per_s,
                "dropped": self.dropped, "dropped_bytes": self.dropped_bytes, "tx_buffer": self.capacity,
                "max_fill_bytes": self.max_fill,
                "latency_mean_s": self._latency_sum / self.frames if self.frames else math.nan,
                "latency_max_s": self.latency_max_s if self.frames else math.nan,
                "by_message": {name(i): {"frames": r[0], "bytes": r[1], "dropped": r[2],
                                         "bytes_per_frame": r[1] / r[0] if r[0] else math.nan,
                                         "bytes_per_s": r[1] / span if span > 0.0 else math.nan}
                               for i, r in sorted(self.by_id.items(), key=lambda kv: -kv[1][1])}}


class Px4StreamScheduler:
    """PX4's stream scheduling on one link: which offered stream messages PX4 would send.

    ``intervals``: msg id -> configured interval [s] (inf = off) of the streams; ``sizes``:
    msg id -> PX4's size estimate [bytes] (``get_size()``: the full payload length + 12);
    ``const_ids``: constant-rate streams (never scaled). Messages that are not streams (ACKs,
    STATUSTEXT, parameters, requested messages) are not this class's business."""

    def __init__(self, datarate: int, sizes: dict, const_ids=(), flow_control: bool = False):
        self.datarate = int(datarate)
        self.sizes = dict(sizes)
        self.const_ids = frozenset(const_ids)
        self.flow_control = flow_control
        self.loop_margin_us = (main_loop_delay_us(self.datarate) // 10) * 3
        self.rate_mult = 1.0
        self.rate_mult_min = 1.0
        self._intervals: dict = {}
        self._last_sent_us: dict[int, int] = {}
        self.offered: dict[int, int] = {}
        self.sent: dict[int, int] = {}

    def configure(self, intervals: dict) -> None:
        """Take the streams' intervals (PX4 recomputes its multiplier when they change)."""
        if intervals == self._intervals:
            return
        self._intervals = dict(intervals)
        self.rate_mult = px4_rate_mult(((self.sizes.get(i, MAVLINK2_NON_PAYLOAD_BYTES), s, i in self.const_ids)
                                        for i, s in self._intervals.items()), self.datarate, self.flow_control)
        self.rate_mult_min = min(self.rate_mult_min, self.rate_mult)

    def is_stream(self, msg_id: int) -> bool:
        return msg_id in self._intervals

    def interval_us(self, msg_id: int) -> int:
        """The interval PX4 schedules the stream at: ``int interval = _interval; interval /=
        get_rate_mult()`` (an int, so truncated) unless constant-rate."""
        base = int(self._intervals[msg_id] * 1e6)
        return base if msg_id in self.const_ids else int(base / self.rate_mult)

    def admit(self, msg_id: int, t: float) -> bool:
        """``MavlinkStream::update(t)``: True if PX4 sends this stream's message at ``t``."""
        self.offered[msg_id] = self.offered.get(msg_id, 0) + 1
        t_us = int(round(t * 1e6))
        last = self._last_sent_us.get(msg_id)
        if msg_id in self.const_ids or self.rate_mult >= 1.0:
            # the simulated PX4 already sends the stream at its interval: a second scheduler
            # in series would only drop messages where the two grids disagree in phase
            self._last_sent_us[msg_id] = t_us
        elif last is None:                             # never sent: at once
            self._last_sent_us[msg_id] = t_us
        else:
            if last > t_us:
                return False
            interval = self.interval_us(msg_id)
            dt = t_us - last
            if not dt > interval - self.loop_margin_us:
                return False
            # keep the average rate: advance by one interval unless far behind
            self._last_sent_us[msg_id] = last + interval if int(1.5 * interval) > dt else t_us
        self.sent[msg_id] = self.sent.get(msg_id, 0) + 1
        return True

    def summary(self, names=None) -> dict:
        name = names or (lambda i: str(i))
        streams = {}
        for i, s in sorted(self._intervals.items()):
            if not (math.isfinite(s) and s > 0.0):
                continue
            hz = 1.0 / s
            scaled = i not in self.const_ids and self.rate_mult < 1.0
            streams[name(i)] = {"configured_hz": hz, "scheduled_hz": 1e6 / self.interval_us(i),
                                "offered": self.offered.get(i, 0), "sent": self.sent.get(i, 0),
                                "scaled": scaled, "px4_size_bytes": self.sizes.get(i, MAVLINK2_NON_PAYLOAD_BYTES)}
        demand = sum(v["px4_size_bytes"] * v["configured_hz"] for v in streams.values())
        return {"px4_datarate_bytes_per_s": self.datarate, "rate_mult": self.rate_mult,
                "rate_mult_min": self.rate_mult_min, "stream_demand_bytes_per_s": demand,
                "scaled_streams": sorted(k for k, v in streams.items() if v["scaled"]), "streams": streams}


class UartLink:
    """Both directions of a serial link between the vehicle (PX4) and the companion.

    ``down``: vehicle -> companion (PX4's streams, gated by :attr:`scheduler`); ``up``:
    companion -> vehicle (setpoints, odometry, commands: the companion's MAVLink library does
    not scale). ``sizes``/``const_ids`` as :class:`Px4StreamScheduler`."""

    def __init__(self, spec: LinkSpec, sizes: dict, const_ids=(), tx_buffer_down: int = TX_BUFFER_DOWN,
                 tx_buffer_up: int = TX_BUFFER_UP):
        if spec.kind != "serial":
            raise ValueError(f"UartLink needs a serial link spec, got {spec.text!r}")
        self.spec = spec
        wire = wire_bytes_per_s(spec.baud)
        self.down = Serializer(wire, tx_buffer_down)
        self.up = Serializer(wire, tx_buffer_up)
        self.scheduler = Px4StreamScheduler(px4_datarate(spec.baud, spec.mav_rate), sizes, const_ids)

    def offer_down(self, t: float, msg_id: int, nbytes: int, payload=None) -> float | None:
        return self.down.offer(t, nbytes, payload, msg_id)

    def offer_up(self, t: float, msg_id: int, nbytes: int, payload=None) -> float | None:
        return self.up.offer(t, nbytes, payload, msg_id)

    def summary(self, names=None) -> dict:
        return {"link": self.spec.text, "baud": self.spec.baud, "wire_bytes_per_s": self.down.bytes_per_s,
                "down": self.down.summary(names), "up": self.up.summary(names),
                "px4_streams": self.scheduler.summary(names)}
