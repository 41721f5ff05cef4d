"""EPOS2 emulator: every profile node as an EPOS2 on a CAN bus.

* :mod:`.sdo_server` — the SDO server protocol: expedited/segmented, abort codes (pure).
* :mod:`.node` — one EPOS2: object dictionary, NMT, heartbeat, CiA-402, PDO mapping as the
  master writes it, 64-record FIFO with 0x20C4:1 bits, PVT at 1 ms, EMCY, faults (pure:
  frames in, timestamped frames out).
* :mod:`.faults` — fault injection specifications.
* :mod:`.runner` — the nodes on a python-can ``virtual`` bus in a thread, with bus-time model.
* :mod:`.sim` — a deterministic discrete-event simulation of host + bus + nodes (benchmarks).
"""
