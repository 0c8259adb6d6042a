"""The decentralized runtime: the team as one node per robot and one for the plant, each on its
own wall clock, over a transport (in-process ``local`` or eclipse-zenoh); see
docs/decentralized.md.

- :mod:`~da3c_opt.runtime.codec`: the fixed binary message layout;
- :mod:`~da3c_opt.runtime.transport`: the transport interface, keys, ``local``, fault injection;
- :mod:`~da3c_opt.runtime.zenoh_transport`: the zenoh peer transport;
- :mod:`~da3c_opt.runtime.node`: timing (paced loop), liveness (heartbeats), inbox, counters;
- :mod:`~da3c_opt.runtime.roles`: what the plant and a controller do at each slot;
- :mod:`~da3c_opt.runtime.own_arm`: E3's arms, joints in the plant, command and capability in
  each robot's node;
- :mod:`~da3c_opt.runtime.child`: one node as an OS process;
- :mod:`~da3c_opt.runtime.supervisor`: starts, kills, restarts and gathers the nodes;
- :mod:`~da3c_opt.runtime.report`: the JSON of ``da3c team``.
"""
