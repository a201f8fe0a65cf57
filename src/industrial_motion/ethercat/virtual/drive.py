"""Virtual CiA 402 servo drive in cyclic synchronous position mode (CSP), behind an emulated ESC.

The drive is the application of one :class:`.esc.EscSlave`: it checks AL state transitions
(mailbox and process data SyncManager configuration, DC SYNC0 when 0x1C32:01 asks for it), runs
the CoE server over its object dictionary, decodes the RxPDO (controlword, target position, mode)
and encodes the TxPDO (statusword, actual position / velocity, following error, error code).

Power state machine: CiA 402-2 (IEC 61800-7-201) Figure 6, statusword patterns Table 30 and
controlword commands Table 29, as constants below. Fault reset acts on the rising edge of
controlword bit 7.

Servo model (all in encoder increments, "counts"), per control cycle of length ``dt``:

.. math::
    v_c = k_{ff} \\frac{x_t[k] - x_t[k-1]}{dt} + K_p (x_t[k] - \\hat x[k]),\\qquad
    K_p = 2 \\pi f_{bw}

``v_c`` saturated to ±v_max (0x607F) and its change to ±a_max·dt (0x60C5), then
``x += v dt``; the encoder reports ``round(x)`` (or a frozen value). With ``k_ff = 0`` a ramp of
slope ``v`` is followed with the steady-state lag ``v / K_p`` measured at the master (one cycle
earlier sample, exact for the discrete model).

Faults (statusword bit 3, 0x603F, emergency message): following error |0x60F4| > 0x6065 for
longer than 0x6066 (0x8611), a target increment larger than the velocity limit allows in one
interpolation period (0x8612), loss of process data while enabled — SM watchdog or leaving OP —
handled per 0x6007 (fault 0x8130), and faults injected by :mod:`.bus`.

Synchronisation: with SYNC0 activated by the master (0x0981 = 3) 0x1C32:01 reads 2, the cycle
is 0x09A0 and SAFE-OP -> OP waits for the first pulse (start 0x0990; AL status code 0x002D after
the timeout); otherwise it is SM2-synchronous with the cycle 0x60C2. Writing 0x1C32:01 = 2 makes
SYNC0 mandatory for PRE-OP -> SAFE-OP (AL status code 0x0030).

Time base: in OP the simulated world advances one control cycle per output frame received (the
frame stands for the SYNC0 pulse or SM2 event a real drive runs its cycle on), so a host stall
pauses the simulation instead of faulting it (no following error, target step or catch-up burst).
The ESC's DC clock (0x0910) and SM watchdog keep wall-clock time, as on real hardware: a master
silent for longer than the watchdog (100 ms by default) drops the drive to SAFE-OP with 0x8130.
Outside OP no process data paces the drive; its own timer runs the cycles (SYNC0 pulses with DC).
"""
import math
import struct

from . import coe
from .coe import RO, ObjectDictionary, SdoAbort, SdoAbortCode, SdoServer
from .drive_objects import add_communication_objects, add_drive_profile_objects
from .esc import EscApplication
from .registers import (EC_STATE_INIT, EC_STATE_OPERATIONAL, EC_STATE_PRE_OP, EC_STATE_SAFE_OP, AlStatusCode,
                        SM_CONTROL_DIRECTION_MASK, SM_CONTROL_MODE_MASK, SM_DIRECTION_READ, SM_DIRECTION_WRITE,
                        SM_MODE_BUFFERED, SM_MODE_MAILBOX)
from .description import DEFAULT_RXPDO, DEFAULT_TXPDO
from .objects import (CONTROLWORD, CW_FAULT_RESET, Cia402State, ControlCommand, ERROR_COMMUNICATION, ERROR_FOLLOWING,
                      ERROR_REFERENCE_LIMIT, ERROR_REGISTER_COMMUNICATION, ERROR_REGISTER_GENERIC, IDENTITY,
                      MAX_PDO_BYTES, MODES_OF_OPERATION, MODE_CSP, MODE_NONE, OBJECT_NAMES, PdoMapping, RXPDO_MAPPING,
                      SM2_OUTPUTS_START, SM3_INPUTS_START, STATUSWORD_PATTERN, SW_DRIVE_FOLLOWS_COMMAND,
                      SW_FOLLOWING_ERROR, SW_REMOTE, SW_VOLTAGE_ENABLED, SYNC_MODE_DC_SYNC0, SYNC_MODE_FREE_RUN,
                      SYNC_MODE_SM2, TARGET_POSITION, TXPDO_MAPPING)

TARGET_STEP_TOLERANCE = 1.5  # allowed target increment per period, in units of v_max * period
MAX_CATCH_UP_STEPS = 50  # control cycles run at most per service call outside OP (after a stall)


def _matches(cw, command):
    return cw & command[0] == command[1]


class VirtualDrive(EscApplication):
    """CiA 402 CSP drive: object dictionary, power state machine, servo model, process data."""

    def __init__(self, desc):
        self.desc = desc
        self.sii = desc.sii()
        p = desc.servo
        self.counts_per_rad = p.counts_per_rad
        self.kp = 2.0 * math.pi * p.bandwidth_hz
        self.kff = p.velocity_feedforward
        self.max_velocity = int(round(p.max_velocity * self.counts_per_rad))  # counts/s (0x607F)
        self.max_acceleration = int(round(p.max_acceleration * self.counts_per_rad))  # counts/s^2
        self.quick_stop_decel = int(round(p.quick_stop_deceleration * self.counts_per_rad))
        self.fe_window = int(round(p.following_error_window * self.counts_per_rad))
        self.fe_timeout_ms = int(round(p.following_error_timeout * 1000.0))
        self.state = Cia402State.SWITCH_ON_DISABLED  # transitions 0 and 1 run at power-up
        self.x = desc.initial_position * self.counts_per_rad  # true position, counts
        self.v = 0.0  # counts/s
        self.measured = int(round(self.x))
        self.encoder_frozen = False
        self.target = self.measured
        self.prev_target = self.measured
        self.controlword = 0
        self.mode = MODE_NONE
        self.mode_display = MODE_NONE
        self.error_code = 0
        self.error_register = 0
        self.following_error = 0
        self.fe_exceeded_s = 0.0
        self.abort_option = 1
        self.quick_stop_option = 2
        self.interp_value, self.interp_index = 1, -3
        self.sync_mode = SYNC_MODE_SM2
        self.rx_map = PdoMapping(list(DEFAULT_RXPDO))
        self.tx_map = PdoMapping(list(DEFAULT_TXPDO))
        self.scratch = bytes(200)
        self.esc = None
        self._rx_codec = ()
        self._tx_codec = ()
        self._tx_size = 0
        self.od = ObjectDictionary(state=lambda: self.esc.al_state if self.esc is not None else EC_STATE_INIT)
        self._build_od()
        self.sdo = SdoServer(self.od, self.sii.rx_mailbox[1])
        self.sdo.object_names.update(OBJECT_NAMES)
        self.sdo.object_types.update({IDENTITY: (coe.OBJECT_CODE_RECORD, coe.IDENTITY_TYPE),
                                      RXPDO_MAPPING: (coe.OBJECT_CODE_RECORD, coe.PDO_MAPPING_TYPE),
                                      TXPDO_MAPPING: (coe.OBJECT_CODE_RECORD, coe.PDO_MAPPING_TYPE)})
        self.last_step_ns = None
        self.cycles = 0
        self.fault_detail = ""  # why the last fault this drive raised itself was raised (diagnostics)
        self._sync0_generation = -1
        self._sync0_events = 0

    # ------------------------------------------------------------------ units
    @property
    def period(self):
        """Interpolation period 0x60C2, s."""
        return self.interp_value * 10.0 ** self.interp_index

    @property
    def _period_ns(self):
        return max(1, int(round(self.period * 1e9)))

    # ------------------------------------------------------------------ object dictionary
    def _build_od(self):
        add_communication_objects(self, self.od)
        add_drive_profile_objects(self, self.od)

    def _model_text(self):
        p = self.desc.servo
        text = (f"Virtual CiA 402 CSP servo drive '{self.desc.name}'. Position loop bandwidth {p.bandwidth_hz} Hz, "
                f"velocity feed-forward {p.velocity_feedforward}, velocity limit {p.max_velocity} rad/s, "
                f"acceleration limit {p.max_acceleration} rad/s^2, encoder {p.counts_per_revolution} increments "
                f"per motor revolution, gear ratio {p.gear_ratio}, following error window "
                f"{p.following_error_window} rad for {p.following_error_timeout} s.")
        return text.encode("ascii")

    def _map_count_getter(self, mapping):
        return lambda: len(mapping.entries)

    def _map_count_setter(self, mapping, output):
        def setter(n):
            if n == 0:
                mapping.pending = {}
                mapping.entries = []
                return
            entries = [mapping.pending.get(sub) for sub in range(1, n + 1)]
            if any(e is None for e in entries):
                raise SdoAbort(SdoAbortCode.VALUE_RANGE_EXCEEDED)
            if sum(b for _i, _s, b in entries) > 8 * MAX_PDO_BYTES:
                raise SdoAbort(SdoAbortCode.PDO_LENGTH_EXCEEDED)
            mapping.entries = entries
        return setter

    def _map_entry_getter(self, mapping, sub):
        def getter():
            entries = mapping.entries
            if sub <= len(entries):
                i, s, b = entries[sub - 1]
            elif not entries and sub in mapping.pending:
                i, s, b = mapping.pending[sub]
            else:
                return 0
            return (i << 16) | (s << 8) | b
        return getter

    def _map_entry_setter(self, mapping, sub, output):
        def setter(value):
            if mapping.entries:
                raise SdoAbort(SdoAbortCode.SUBINDEX0_MUST_BE_ZERO)
            index, subindex, bits = value >> 16, (value >> 8) & 0xFF, value & 0xFF
            try:
                entry = self.od.entry(index, subindex)
            except SdoAbort:
                raise SdoAbort(SdoAbortCode.CANNOT_BE_MAPPED) from None
            if not entry.pdo_mappable or entry.bit_length != bits or (output and entry.access == RO):
                raise SdoAbort(SdoAbortCode.CANNOT_BE_MAPPED)
            mapping.pending[sub] = (index, subindex, bits)
        return setter

    def _assign_checker(self, mapping, pdo):
        def check(value):
            if mapping.assigned != 0:
                raise SdoAbort(SdoAbortCode.SUBINDEX0_MUST_BE_ZERO)
            if value != pdo:
                raise SdoAbort(SdoAbortCode.VALUE_RANGE_EXCEEDED)
        return check

    def _set_sync_mode(self, value):
        if value not in (SYNC_MODE_FREE_RUN, SYNC_MODE_SM2, SYNC_MODE_DC_SYNC0):
            raise SdoAbort(SdoAbortCode.VALUE_RANGE_EXCEEDED)
        self.sync_mode = value

    def _set_mode_sdo(self, value):
        if value not in (MODE_NONE, MODE_CSP):
            raise SdoAbort(SdoAbortCode.VALUE_RANGE_EXCEEDED)
        self._set_mode(value)

    def _set_mode(self, value):
        self.mode = value
        if value in (MODE_NONE, MODE_CSP):
            if value != self.mode_display:
                self.prev_target = self.target = self.measured
            self.mode_display = value

    def _set_target(self, value):
        self.target = value

    # ------------------------------------------------------------------ ESC application
    def attach(self, esc):
        self.esc = esc

    def check_state_change(self, esc, current, requested):
        if requested == EC_STATE_PRE_OP and current == EC_STATE_INIT:
            if not (self._sm_ok(esc, 0, self.sii.rx_mailbox, SM_MODE_MAILBOX, SM_DIRECTION_WRITE)
                    and self._sm_ok(esc, 1, self.sii.tx_mailbox, SM_MODE_MAILBOX, SM_DIRECTION_READ)):
                return AlStatusCode.INVALID_MAILBOX_CONFIGURATION_PREOP
        if requested == EC_STATE_SAFE_OP and current == EC_STATE_PRE_OP:
            rx_bytes = sum(b for _i, _s, b in self.rx_map.active()) // 8
            tx_bytes = sum(b for _i, _s, b in self.tx_map.active()) // 8
            if not self._sm_ok(esc, 2, (SM2_OUTPUTS_START, rx_bytes), SM_MODE_BUFFERED, SM_DIRECTION_WRITE):
                return AlStatusCode.INVALID_OUTPUT_CONFIGURATION
            if not self._sm_ok(esc, 3, (SM3_INPUTS_START, tx_bytes), SM_MODE_BUFFERED, SM_DIRECTION_READ):
                return AlStatusCode.INVALID_INPUT_CONFIGURATION
            if self.sync_mode == SYNC_MODE_DC_SYNC0 and not esc.sync0_active:
                return AlStatusCode.INVALID_DC_SYNC_CONFIGURATION
        return AlStatusCode.NO_ERROR

    @staticmethod
    def _sm_ok(esc, n, area, mode, direction):
        cfg = esc.sm_config(n)
        if area[1] == 0:
            return cfg is None
        return (cfg is not None and cfg[0] == area[0] and cfg[1] == area[1]
                and cfg[2] & SM_CONTROL_MODE_MASK == mode and cfg[2] & SM_CONTROL_DIRECTION_MASK == direction)

    def state_changed(self, esc, previous, current):
        if current == EC_STATE_SAFE_OP and previous == EC_STATE_PRE_OP:
            self._compile_pdos()
            self.pack_inputs()
        if previous == EC_STATE_OPERATIONAL and current < EC_STATE_OPERATIONAL:
            self.communication_lost()
        if current == EC_STATE_INIT or (previous == EC_STATE_INIT and current == EC_STATE_PRE_OP):
            # the mailbox handler (re)starts: no transfer in progress, no counter to compare with
            self.sdo.upload_state = self.sdo.download_state = None
            self.sdo.last_counter = 0

    def mailbox_received(self, esc, request):
        return self.sdo.handle(request)

    def outputs_received(self, esc, now_ns):
        """One process-data cycle in OP: the outputs, then one control cycle (module docstring)."""
        self._decode_outputs()
        self.step(esc.sync0_cycle_ns * 1e-9 if esc.sync0_active else self.period)
        self.last_step_ns = now_ns
        self.pack_inputs()

    def synchronized(self, esc, now_ns):
        """With SYNC0 active the drive runs its loop on SYNC0: OP only once the first pulse fired."""
        return not esc.sync0_active or esc.system_time(now_ns) >= esc.sync0_start_ns

    def watchdog_expired(self, esc):
        """SM watchdog: the ESC left OP; the reaction runs in state_changed()."""

    def service(self, esc, now_ns):
        """Outside OP: run the control cycles due at ``now_ns`` (SYNC0 events, or the drive's timer)."""
        if self.last_step_ns is None:
            self.last_step_ns = now_ns
            return
        if esc.al_state == EC_STATE_OPERATIONAL:
            self._sync0_generation = -1  # OP runs on process data; SYNC0 counting restarts after
            return
        if esc.sync0_active:
            # SYNC0 fires at system times start (0x0990) + k * cycle (0x09A0); one control cycle each
            cycle = esc.sync0_cycle_ns
            elapsed = esc.system_time(now_ns) - esc.sync0_start_ns
            events = elapsed // cycle + 1 if elapsed >= 0 else 0
            if esc.sync0_generation != self._sync0_generation:
                self._sync0_generation = esc.sync0_generation
                self._sync0_events = events
            due = events - self._sync0_events
            if due > 0:
                for _ in range(min(due, MAX_CATCH_UP_STEPS)):
                    self.step(cycle * 1e-9)
                self._sync0_events = events
                self.last_step_ns = now_ns
                self.pack_inputs()
        else:
            # no outputs arrive outside OP: the drive's own timer keeps its control loop (and fault
            # reactions) running
            period_ns = self._period_ns
            due = (now_ns - self.last_step_ns) // period_ns
            if due > 2:
                for _ in range(min(due, MAX_CATCH_UP_STEPS)):
                    self.step(self.period)
                self.last_step_ns += due * period_ns
                self.pack_inputs()

    # ------------------------------------------------------------------ process data codecs
    def _compile_pdos(self):
        fmt = {8: "<b", 16: "<H", 32: "<i"}
        rx, offset = [], 0
        for index, sub, bits in (self.rx_map.active()):
            entry = self.od.entry(index, sub)
            code = entry.codec.format if entry.codec is not None else fmt[bits]
            setter = {CONTROLWORD: self.write_controlword, TARGET_POSITION: self._set_target,
                      MODES_OF_OPERATION: self._set_mode}.get(index, entry.set)
            rx.append((offset, struct.Struct(code), setter, index))
            offset += bits // 8
        tx, offset = [], 0
        for index, sub, bits in (self.tx_map.active()):
            entry = self.od.entry(index, sub)
            tx.append((offset, entry.codec, entry.get if entry.get is not None else (lambda e=entry: e.value)))
            offset += bits // 8
        self._rx_codec = tuple(rx)
        self._tx_codec = tuple(tx)
        self._tx_size = offset

    def _decode_outputs(self):
        mem = self.esc.mem
        base = SM2_OUTPUTS_START
        target = None
        cw = None
        for offset, codec, setter, index in self._rx_codec:
            value = codec.unpack_from(mem, base + offset)[0]
            if index == TARGET_POSITION:
                target = value
            elif index == CONTROLWORD:
                cw = value
            elif setter is not None:
                setter(value)
        if cw is not None:
            self.write_controlword(cw)
        if target is not None:
            self._new_target(target)

    def pack_inputs(self):
        """Write the TxPDO into the input SM buffer (0x1180)."""
        if self.esc is None:
            return
        mem = self.esc.mem
        base = SM3_INPUTS_START
        for offset, codec, getter in self._tx_codec:
            codec.pack_into(mem, base + offset, getter())

    # ------------------------------------------------------------------ CiA 402 power state machine
    def statusword(self):
        sw = STATUSWORD_PATTERN[self.state] | SW_REMOTE
        if self.state in (Cia402State.READY_TO_SWITCH_ON, Cia402State.SWITCHED_ON, Cia402State.OPERATION_ENABLED,
                          Cia402State.QUICK_STOP_ACTIVE):
            sw |= SW_VOLTAGE_ENABLED
        if self.state == Cia402State.OPERATION_ENABLED and self.mode_display == MODE_CSP:
            sw |= SW_DRIVE_FOLLOWS_COMMAND
        if self.fe_window and abs(self.following_error) > self.fe_window:
            sw |= SW_FOLLOWING_ERROR
        return sw

    def write_controlword(self, cw):
        previous_cw = self.controlword
        self.controlword = cw
        s = self.state
        S = Cia402State
        if s == S.FAULT:
            if cw & CW_FAULT_RESET and not previous_cw & CW_FAULT_RESET:  # transition 15, rising edge
                self.error_code = 0
                self.error_register = 0
                self.fe_exceeded_s = 0.0
                self.state = S.SWITCH_ON_DISABLED
            return
        if s in (S.FAULT_REACTION_ACTIVE, S.NOT_READY_TO_SWITCH_ON) or cw & CW_FAULT_RESET:
            return
        if _matches(cw, ControlCommand.DISABLE_VOLTAGE):
            if s in (S.READY_TO_SWITCH_ON, S.SWITCHED_ON, S.OPERATION_ENABLED, S.QUICK_STOP_ACTIVE):
                self.state = S.SWITCH_ON_DISABLED  # transitions 7, 10, 9, 12
        elif _matches(cw, ControlCommand.QUICK_STOP):
            if s in (S.READY_TO_SWITCH_ON, S.SWITCHED_ON):
                self.state = S.SWITCH_ON_DISABLED  # transitions 7, 10
            elif s == S.OPERATION_ENABLED:
                self.state = S.QUICK_STOP_ACTIVE  # transition 11
        elif _matches(cw, ControlCommand.SHUTDOWN):
            if s in (S.SWITCH_ON_DISABLED, S.SWITCHED_ON, S.OPERATION_ENABLED):
                self.state = S.READY_TO_SWITCH_ON  # transitions 2, 6, 8
        elif _matches(cw, ControlCommand.SWITCH_ON):  # == DISABLE_OPERATION
            if s == S.READY_TO_SWITCH_ON:
                self.state = S.SWITCHED_ON  # transition 3
            elif s == S.OPERATION_ENABLED:
                self.state = S.SWITCHED_ON  # transition 5
        elif _matches(cw, ControlCommand.ENABLE_OPERATION):
            if s == S.READY_TO_SWITCH_ON:
                self.state = S.SWITCHED_ON  # transition 3 (switch on + enable operation)
                self._enable()
            elif s == S.SWITCHED_ON:
                self._enable()  # transition 4

    def _enable(self):
        self.state = Cia402State.OPERATION_ENABLED
        self.prev_target = self.target = self.measured  # no jump: follow from where the axis is
        self.fe_exceeded_s = 0.0

    def _new_target(self, target):
        if self.state != Cia402State.OPERATION_ENABLED or self.mode_display != MODE_CSP:
            self.target = self.prev_target = target
            return
        # compared with the previous *received* target: the master's per-cycle increment, whatever
        # the phase of the frames relative to the drive's own cycles
        limit = self.max_velocity * self.period * TARGET_STEP_TOLERANCE
        if abs(target - self.target) > limit:
            self.fault_detail = (f"target step {target - self.target:+.0f} counts > {limit:.0f} counts "
                                 f"(0x607F x period x {TARGET_STEP_TOLERANCE:g}): target {self.target:.0f} -> {target:.0f} "
                                 f"after control cycle {self.cycles}")
            self.raise_fault(ERROR_REFERENCE_LIMIT)
            return
        self.target = target

    def raise_fault(self, code):
        """Enter Fault reaction active with 0x603F = ``code`` (transition 13)."""
        if self.state in (Cia402State.FAULT, Cia402State.FAULT_REACTION_ACTIVE):
            return
        if code != ERROR_REFERENCE_LIMIT:
            self.fault_detail = ""
        self.error_code = code
        self.error_register = ERROR_REGISTER_GENERIC | (ERROR_REGISTER_COMMUNICATION if code == ERROR_COMMUNICATION else 0)
        self.state = Cia402State.FAULT_REACTION_ACTIVE
        if self.esc is not None:
            self.esc.post_mailbox(self.sdo.emergency(code, self.error_register))
        self.pack_inputs()

    def communication_lost(self):
        """Process data lost while powered: react per 0x6007 (abort connection option code)."""
        S = Cia402State
        if self.state not in (S.OPERATION_ENABLED, S.SWITCHED_ON, S.READY_TO_SWITCH_ON, S.QUICK_STOP_ACTIVE):
            return
        if self.abort_option == 1:
            self.raise_fault(ERROR_COMMUNICATION)
        elif self.abort_option == 2:
            self.state = S.SWITCH_ON_DISABLED
        elif self.abort_option == 3 and self.state == S.OPERATION_ENABLED:
            self.state = S.QUICK_STOP_ACTIVE
        self.pack_inputs()

    # ------------------------------------------------------------------ servo model
    def step(self, dt):
        """One control cycle of ``dt`` seconds."""
        S = Cia402State
        s = self.state
        a_max = self.max_acceleration
        if s == S.OPERATION_ENABLED and self.mode_display == MODE_CSP:
            v_ff = self.kff * (self.target - self.prev_target) / dt
            self.prev_target = self.target
            v_cmd = v_ff + self.kp * (self.target - self.measured)
        elif s in (S.QUICK_STOP_ACTIVE, S.FAULT_REACTION_ACTIVE):
            a_max = self.quick_stop_decel
            v_cmd = 0.0
            if abs(self.v) <= a_max * dt:
                self.v = 0.0
                self.state = S.SWITCH_ON_DISABLED if s == S.QUICK_STOP_ACTIVE else S.FAULT
                self.target = self.prev_target = self.measured
        elif s == S.OPERATION_ENABLED:
            v_cmd = 0.0
        else:
            self.v = 0.0  # power stage off: the brake holds the axis
            v_cmd = 0.0
            self.target = self.prev_target = self.measured
        vmax = self.max_velocity
        if v_cmd > vmax:
            v_cmd = vmax
        elif v_cmd < -vmax:
            v_cmd = -vmax
        dv_max = a_max * dt
        dv = v_cmd - self.v
        if dv > dv_max:
            dv = dv_max
        elif dv < -dv_max:
            dv = -dv_max
        self.v += dv
        self.x += self.v * dt
        if not self.encoder_frozen:
            self.measured = int(round(self.x))
        self.cycles += 1
        if self.state == S.OPERATION_ENABLED:
            self.following_error = self.target - self.measured
            if self.fe_window and abs(self.following_error) > self.fe_window:
                self.fe_exceeded_s += dt
                if self.fe_exceeded_s * 1000.0 > self.fe_timeout_ms:
                    self.raise_fault(ERROR_FOLLOWING)
            else:
                self.fe_exceeded_s = 0.0
        else:
            self.following_error = 0


__all__ = ["VirtualDrive"]
