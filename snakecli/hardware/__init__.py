"""Hardware layer: CANopen / EPOS2 streaming and the EPOS2 emulator.

Modules, one job each (pure ones import no canopen):

* :mod:`.epos2` — the EPOS2 facts: object indices and bits (``objects``), unit and range
  checks (``units``), PVT record packing (``records``), the CiA-402 state machine (``state``),
  the configuration sequence as data (``config``) and the drive layer over python-canopen
  (``drive``).
* :mod:`.bustime` — CAN frame bits, worst-case stuffing, bus-load budget (pure).
* :mod:`.buffer` — the adaptive buffer controller (pure, clock-injected).
* :mod:`.engine` — the streaming engine: records, feedback, fault detection (pure, frames in/out).
* :mod:`.streamer` — orchestration on a real (or virtual) bus through python-canopen.
* :mod:`.emulator` — EPOS2 emulator: node model, virtual-bus runner, discrete-event simulator.
* :mod:`.interfaces`, :mod:`.canlog` — opening a python-can bus by name; frame logs.

CAN and SDO exceptions never leave this package: they become :mod:`snakecli.errors` types.
"""
