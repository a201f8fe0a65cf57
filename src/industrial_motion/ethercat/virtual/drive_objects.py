"""The object dictionary of a :class:`~industrial_motion.ethercat.virtual.drive.VirtualDrive`, bound to its state:
the communication area (0x1000-0x1FFF: identity, PDO mapping and assignment, SyncManager types and
parameters, CiA 301 / ETG.1000.6) and the drive profile objects (0x603F-0x60FF, CiA 402: controlword,
statusword, modes, positions, limits, encoder and gear, interpolation period). Values in the drive's units
(encoder counts, counts/s, counts/s^2)."""
from . import coe
from .coe import RO, RW, OdEntry
from .objects import (ABORT_CONNECTION_OPTION, CONTROLWORD, DEVICE_NAME, DEVICE_TYPE, DEVICE_TYPE_SERVO, ERROR_CODE,
                      ERROR_REGISTER, FOLLOWING_ERROR_ACTUAL, FOLLOWING_ERROR_TIMEOUT, FOLLOWING_ERROR_WINDOW,
                      GEAR_RATIO, HARDWARE_VERSION, IDENTITY, INTERPOLATION_TIME_PERIOD, MAX_ACCELERATION,
                      MAX_PDO_ENTRIES, MAX_PROFILE_VELOCITY, MODES_OF_OPERATION, MODES_OF_OPERATION_DISPLAY,
                      POSITION_ACTUAL_VALUE, POSITION_ENCODER_RESOLUTION, QUICK_STOP_DECELERATION, QUICK_STOP_OPTION,
                      RXPDO_ASSIGN, RXPDO_MAPPING, SCRATCH_BUFFER, SERVO_MODEL_DESCRIPTION, SM_COMM_TYPE,
                      SM_OUTPUT_PARAMETER, SOFTWARE_VERSION, STATUSWORD, SUPPORTED_DRIVE_MODES, SUPPORTED_MODES_CSP,
                      SYNC_MODE_DC_SYNC0, TARGET_POSITION, TXPDO_ASSIGN, TXPDO_MAPPING, VELOCITY_ACTUAL_VALUE)
from .registers import EC_STATE_PRE_OP
from .sii import SM_TYPE_INPUTS, SM_TYPE_MAILBOX_IN, SM_TYPE_MAILBOX_OUT, SM_TYPE_OUTPUTS


def add_communication_objects(drive, od):
    """0x1000-0x1FFF of ``drive`` into ``od``: device type and name, error register, identity (0x1018), the
    RxPDO / TxPDO mappings (0x1600 / 0x1A00, writable in PRE-OP) and assignments (0x1C12 / 0x1C13), SM
    communication types (0x1C00), SM2 parameters (0x1C32: synchronisation type, cycle time); the manufacturer
    objects (servo model text, scratch buffer) and 0x6007, the abort connection option code."""
    d = drive.desc
    od.add(DEVICE_TYPE, {0: OdEntry("Device type", coe.UNSIGNED32, RO, DEVICE_TYPE_SERVO)})
    od.add(ERROR_REGISTER, {0: OdEntry("Error register", coe.UNSIGNED8, RO, get=lambda: drive.error_register)})
    od.add(DEVICE_NAME, {0: OdEntry("Manufacturer device name", coe.VISIBLE_STRING, RO, d.name.encode())})
    od.add(HARDWARE_VERSION, {0: OdEntry("Manufacturer hardware version", coe.VISIBLE_STRING, RO, b"vESC-1")})
    od.add(SOFTWARE_VERSION, {0: OdEntry("Manufacturer software version", coe.VISIBLE_STRING, RO, b"1.0.0")})
    od.add(IDENTITY, {
        0: OdEntry("Number of entries", coe.UNSIGNED8, RO, 4),
        1: OdEntry("Vendor ID", coe.UNSIGNED32, RO, d.vendor_id),
        2: OdEntry("Product code", coe.UNSIGNED32, RO, d.product_code),
        3: OdEntry("Revision", coe.UNSIGNED32, RO, d.revision),
        4: OdEntry("Serial number", coe.UNSIGNED32, RO, d.serial)})
    preop = (EC_STATE_PRE_OP,)
    for index, mapping, output in ((RXPDO_MAPPING, drive.rx_map, True), (TXPDO_MAPPING, drive.tx_map, False)):
        entries = {0: OdEntry("Number of mapped objects", coe.UNSIGNED8, RW, writable_states=preop,
                              get=drive._map_count_getter(mapping),
                              set=drive._map_count_setter(mapping, output), maximum=MAX_PDO_ENTRIES)}
        for sub in range(1, MAX_PDO_ENTRIES + 1):
            entries[sub] = OdEntry(f"Mapped object {sub}", coe.UNSIGNED32, RW, writable_states=preop,
                                   get=drive._map_entry_getter(mapping, sub),
                                   set=drive._map_entry_setter(mapping, sub, output))
        od.add(index, entries)
    od.add(SM_COMM_TYPE, {0: OdEntry("Number of SMs", coe.UNSIGNED8, RO, 4),
                          1: OdEntry("SM0", coe.UNSIGNED8, RO, SM_TYPE_MAILBOX_OUT),
                          2: OdEntry("SM1", coe.UNSIGNED8, RO, SM_TYPE_MAILBOX_IN),
                          3: OdEntry("SM2", coe.UNSIGNED8, RO, SM_TYPE_OUTPUTS),
                          4: OdEntry("SM3", coe.UNSIGNED8, RO, SM_TYPE_INPUTS)})
    for index, mapping, pdo in ((RXPDO_ASSIGN, drive.rx_map, RXPDO_MAPPING), (TXPDO_ASSIGN, drive.tx_map, TXPDO_MAPPING)):
        od.add(index, {
            0: OdEntry("Number of assigned PDOs", coe.UNSIGNED8, RW, writable_states=preop, maximum=1,
                       get=lambda m=mapping: m.assigned, set=lambda v, m=mapping: setattr(m, "assigned", v)),
            1: OdEntry("PDO 1", coe.UNSIGNED16, RW, writable_states=preop,
                       get=lambda m=mapping, p=pdo: p, check=drive._assign_checker(mapping, pdo),
                       set=lambda v: None)})
    od.add(SM_OUTPUT_PARAMETER, {
        0: OdEntry("Number of entries", coe.UNSIGNED8, RO, 2),
        1: OdEntry("Synchronization type", coe.UNSIGNED16, RW, writable_states=preop,
                   get=lambda: SYNC_MODE_DC_SYNC0 if drive.esc is not None and drive.esc.sync0_active
                   else drive.sync_mode, set=drive._set_sync_mode),
        2: OdEntry("Cycle time", coe.UNSIGNED32, RO, get=lambda: int(round(drive.period * 1e9)))})
    od.add(SERVO_MODEL_DESCRIPTION, {0: OdEntry("Servo model", coe.VISIBLE_STRING, RO, drive._model_text())})
    od.add(SCRATCH_BUFFER, {0: OdEntry("Scratch buffer", coe.OCTET_STRING, RW, bit_length=8 * 200,
                                       get=lambda: drive.scratch, set=lambda v: setattr(drive, "scratch", v))})
    od.add(ABORT_CONNECTION_OPTION, {0: OdEntry("Abort connection option code", coe.INTEGER16, RW,
                                                get=lambda: drive.abort_option,
                                                set=lambda v: setattr(drive, "abort_option", v), minimum=0, maximum=3)})


def add_drive_profile_objects(drive, od):
    """The CiA 402 objects of ``drive`` into ``od`` (0x603F error code,
    0x6040 / 0x6041, 0x605A quick stop option, 0x6060 / 0x6061 modes, 0x6064 / 0x606C actual values, 0x6065 /
    0x6066 following error window and timeout, 0x607A target, 0x607F / 0x6085 / 0x60C5 limits, 0x608F / 0x6091
    encoder and gear, 0x60C2 interpolation period, 0x60F4, 0x6502)."""
    d = drive.desc
    preop = (EC_STATE_PRE_OP,)
    od.add(ERROR_CODE, {0: OdEntry("Error code", coe.UNSIGNED16, RO, pdo_mappable=True, get=lambda: drive.error_code)})
    od.add(CONTROLWORD, {0: OdEntry("Controlword", coe.UNSIGNED16, RW, pdo_mappable=True,
                                    get=lambda: drive.controlword, set=drive.write_controlword)})
    od.add(STATUSWORD, {0: OdEntry("Statusword", coe.UNSIGNED16, RO, pdo_mappable=True, get=drive.statusword)})
    od.add(QUICK_STOP_OPTION, {0: OdEntry("Quick stop option code", coe.INTEGER16, RW, minimum=0, maximum=2,
                                          get=lambda: drive.quick_stop_option,
                                          set=lambda v: setattr(drive, "quick_stop_option", v))})
    od.add(MODES_OF_OPERATION, {0: OdEntry("Modes of operation", coe.INTEGER8, RW, pdo_mappable=True,
                                           get=lambda: drive.mode, set=drive._set_mode_sdo)})
    od.add(MODES_OF_OPERATION_DISPLAY, {0: OdEntry("Modes of operation display", coe.INTEGER8, RO,
                                                   pdo_mappable=True, get=lambda: drive.mode_display)})
    od.add(POSITION_ACTUAL_VALUE, {0: OdEntry("Position actual value", coe.INTEGER32, RO, pdo_mappable=True,
                                              get=lambda: drive.measured)})
    od.add(FOLLOWING_ERROR_WINDOW, {0: OdEntry("Following error window", coe.UNSIGNED32, RW,
                                               get=lambda: drive.fe_window, set=lambda v: setattr(drive, "fe_window", v))})
    od.add(FOLLOWING_ERROR_TIMEOUT, {0: OdEntry("Following error time out", coe.UNSIGNED16, RW,
                                                get=lambda: drive.fe_timeout_ms,
                                                set=lambda v: setattr(drive, "fe_timeout_ms", v))})
    od.add(VELOCITY_ACTUAL_VALUE, {0: OdEntry("Velocity actual value", coe.INTEGER32, RO, pdo_mappable=True,
                                              get=lambda: int(round(drive.v)))})
    od.add(TARGET_POSITION, {0: OdEntry("Target position", coe.INTEGER32, RW, pdo_mappable=True,
                                        get=lambda: drive.target, set=drive._set_target)})
    od.add(MAX_PROFILE_VELOCITY, {0: OdEntry("Max profile velocity", coe.UNSIGNED32, RW, minimum=1,
                                             get=lambda: drive.max_velocity,
                                             set=lambda v: setattr(drive, "max_velocity", v))})
    od.add(QUICK_STOP_DECELERATION, {0: OdEntry("Quick stop deceleration", coe.UNSIGNED32, RW, minimum=1,
                                                get=lambda: drive.quick_stop_decel,
                                                set=lambda v: setattr(drive, "quick_stop_decel", v))})
    od.add(MAX_ACCELERATION, {0: OdEntry("Max acceleration", coe.UNSIGNED32, RW, minimum=1,
                                         get=lambda: drive.max_acceleration,
                                         set=lambda v: setattr(drive, "max_acceleration", v))})
    p = d.servo
    od.add(POSITION_ENCODER_RESOLUTION, {0: OdEntry("Number of entries", coe.UNSIGNED8, RO, 2),
                                         1: OdEntry("Encoder increments", coe.UNSIGNED32, RO, p.counts_per_revolution),
                                         2: OdEntry("Motor revolutions", coe.UNSIGNED32, RO, 1)})
    gear_num, gear_den = _ratio(p.gear_ratio)
    od.add(GEAR_RATIO, {0: OdEntry("Number of entries", coe.UNSIGNED8, RO, 2),
                        1: OdEntry("Motor revolutions", coe.UNSIGNED32, RO, gear_num),
                        2: OdEntry("Shaft revolutions", coe.UNSIGNED32, RO, gear_den)})
    od.add(INTERPOLATION_TIME_PERIOD, {
        0: OdEntry("Highest sub-index supported", coe.UNSIGNED8, RO, 2),
        1: OdEntry("Interpolation time period value", coe.UNSIGNED8, RW, writable_states=preop, minimum=1,
                   get=lambda: drive.interp_value, set=lambda v: setattr(drive, "interp_value", v)),
        2: OdEntry("Interpolation time index", coe.INTEGER8, RW, writable_states=preop, minimum=-6, maximum=-1,
                   get=lambda: drive.interp_index, set=lambda v: setattr(drive, "interp_index", v))})
    od.add(FOLLOWING_ERROR_ACTUAL, {0: OdEntry("Following error actual value", coe.INTEGER32, RO,
                                               pdo_mappable=True, get=lambda: drive.following_error)})
    od.add(SUPPORTED_DRIVE_MODES, {0: OdEntry("Supported drive modes", coe.UNSIGNED32, RO, SUPPORTED_MODES_CSP)})


def _ratio(value):
    """(numerator, denominator) integers for a gear ratio float."""
    for den in (1, 10, 100, 1000, 10000):
        num = value * den
        if abs(num - round(num)) < 1e-9:
            return int(round(num)), den
    return int(round(value * 10000)), 10000


__all__ = ["add_communication_objects", "add_drive_profile_objects"]
