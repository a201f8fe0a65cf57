"""Virtual EtherCAT slaves: emulated ESCs with CiA 402 CSP drives, answering a real master on a veth pair.

Modules: :mod:`.registers` (ESC register map, AL states and codes), :mod:`.esc` (register space, FMMU,
SM, AL state machine, EEPROM, DC, watchdog), :mod:`.objects` (CiA 402 object indices and codes),
:mod:`.description` (servo model and identity of a drive), :mod:`.sii`
(EEPROM image), :mod:`.coe` (SDO mailbox server), :mod:`.drive` (CiA 402 drive and servo model),
:mod:`.datagrams` (ETG.1000.4 command processing through the line), :mod:`.bus` (raw socket, reply
loop, fault injection, the bus in its own process), :mod:`.config` (``config/virtual_drives.yaml``),
:mod:`.veth` (veth pair helper).

Typical use (as root)::

    from industrial_motion.ethercat.virtual import veth
    from industrial_motion.ethercat.virtual.bus import FaultKind
    from industrial_motion.ethercat.virtual.bus_process import VirtualBusProcess
    pair = veth.create("vdrv0m", "vdrv0s")
    bus = VirtualBusProcess.from_config("config/virtual_drives.yaml", "vdrv0s").start()
    # ... pysoem.Master().open("vdrv0m") ...
    bus.inject(FaultKind.DRIVE_FAULT, slave=3, error_code=0x2310)
    bus.stop(); veth.remove(pair)
"""
