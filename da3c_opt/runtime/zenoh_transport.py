"""The ``zenoh`` transport: an eclipse-zenoh session in peer mode.

Defaults keep everything on the machine: the node listens on ``tcp/127.0.0.1:<port>``,
connects to the endpoints it is given, and multicast scouting is off (no discovery traffic
leaves loopback). Across machines, pass each node's own ``listen`` endpoint on its interface
and the others' as ``connect``.

Per-message cost. Publications go to other sessions only and subscriptions take samples of
other sessions only (``Locality.REMOTE``): a node never receives its own messages back (the
inbox would drop them, after zenoh had paid for the delivery). The subscriber's callback runs
on zenoh's receiving thread and only hands the payload's bytes on (the inbox stamps and
queues them). Callbacks rather than zenoh's channel handlers: a channel is drained by the
node at its next step, so the arrival time, which the latency figures need, would be lost,
and it saved little (``benchmarks/zenoh_messages.py``: 0-27 µs of CPU per step of a 500 Hz
subscriber of 1-3 messages per step, of 105-175 µs; ``docs/decentralized.md``).
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from typing import Any

from da3c_opt.errors import InvalidInputError
from da3c_opt.runtime.transport import Callback

#: the zenoh settings of every node (the low-latency unicast transport; QoS must be off with
#: it). Measured with one 500 Hz publisher and one subscriber on loopback: CPU per message
#: 40 % lower on the receiving side than the default batched transport (docs/decentralized.md).
LOW_LATENCY = {"transport/unicast/lowlatency": "true", "transport/unicast/qos/enabled": "false"}
#: what an endpoint looks like: tcp/<host>:<port> or udp/<host>:<port>
ENDPOINT = re.compile(r"^(tcp|udp)/[A-Za-z0-9.\-\[\]:]+:\d{1,5}$")


def check_endpoints(endpoints: Sequence[str], argument: str) -> list[str]:
    """The endpoints as a list; raises InvalidInputError naming ``argument`` for a bad one."""
    out = []
    for e in endpoints:
        if not isinstance(e, str) or not ENDPOINT.match(e) or int(e.rsplit(":", 1)[1]) > 65535:
            raise InvalidInputError(argument, "endpoints like tcp/127.0.0.1:7447", e)
        out.append(e)
    return out


class ZenohTransport:
    """A zenoh peer session (module docstring).

    Args:
        listen: endpoints this node listens on (e.g. ``["tcp/127.0.0.1:7447"]``).
        connect: endpoints of the other nodes.
    """

    def __init__(self, listen: Sequence[str], connect: Sequence[str] = ()) -> None:
        import zenoh

        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("listen/endpoints", json.dumps(check_endpoints(listen, "listen")))
        conf.insert_json5("connect/endpoints", json.dumps(check_endpoints(connect, "connect")))
        conf.insert_json5("scouting/multicast/enabled", "false")
        # one small message per put, written at once (no batching, no priority queues): the
        # loops publish a few 44-140 byte messages per 2 ms step; every node of a team must
        # use the same setting (LOW_LATENCY)
        for k, v in LOW_LATENCY.items():
            conf.insert_json5(k, v)
        self._session = zenoh.open(conf)
        self._remote = zenoh.Locality.REMOTE
        self._pubs: dict[str, Any] = {}
        self._subs: list[Any] = []

    def put(self, key: str, data: bytes) -> None:
        pub = self._pubs.get(key)
        if pub is None:
            pub = self._pubs[key] = self._session.declare_publisher(
                key, allowed_destination=self._remote
            )
        pub.put(data)

    def subscribe(self, expr: str, callback: Callback) -> None:
        def handler(sample: Any) -> None:
            callback(str(sample.key_expr), sample.payload.to_bytes())

        self._subs.append(
            self._session.declare_subscriber(expr, handler, allowed_origin=self._remote)
        )

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        for p in self._pubs.values():
            p.undeclare()
        self._subs, self._pubs = [], {}
        self._session.close()


__all__ = ["ENDPOINT", "LOW_LATENCY", "ZenohTransport", "check_endpoints"]
