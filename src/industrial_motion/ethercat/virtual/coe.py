"""CoE (CANopen over EtherCAT) mailbox server: object dictionary and SDO transfer.

Wire format as SOEM's ``ec_SDOt`` (ethercatcoe.c): mailbox header (length, address, channel /
priority, type | counter << 4), CANopen header (service << 12: 2 = SDO request, 3 = SDO response,
1 = emergency), SDO command byte, index, subindex, data. Implemented (CiA 301 / ETG.1000.6):

* upload (0x40): expedited response ``0x43 | (4 - n) << 2`` for n <= 4 bytes, normal response
  (0x41, complete size, data) when the object fits the mailbox, otherwise segmented upload
  (0x60 / 0x70 requests with toggle bit 0x10, responses carry up to ``mailbox - 9`` bytes,
  last segment bit 0x01, unused-byte count in bits 1-3 when fewer than 7 bytes);
* download expedited (0x23 | (4 - n) << 2), normal (0x21) and segmented (0x00 / 0x10 + toggle),
  responses 0x60 and 0x20 | toggle;
* abort (0x80, sent with CoE service 2 "SDO request" as CANopen's abort transfer) with the
  CiA 301 abort codes of :class:`SdoAbortCode`;
* SDO information (CoE service 8): object list (fragmented over several mailboxes), object
  description and entry description, so a master can browse the dictionary;
* the mailbox counter (header byte 5 bits 4-6): a request repeating the previous non-zero counter
  is a retry of a mailbox already executed and is not executed again (ETG.1000.4 mailbox
  data link layer), so SOEM's frame retries never apply a write twice.
"""
import struct
from dataclasses import dataclass
from typing import Any, Callable, Optional

MBX_HEADER = struct.Struct("<HHBB")
MBX_HEADER_SIZE = 6
MBX_TYPE_ERROR = 0x00
MBX_TYPE_COE = 0x03
MBX_ERROR_SERVICE_NOT_SUPPORTED = 0x0004
MBX_ERROR_UNSUPPORTED_PROTOCOL = 0x0002

COE_SERVICE_EMERGENCY = 0x01
COE_SERVICE_SDO_REQUEST = 0x02
COE_SERVICE_SDO_RESPONSE = 0x03
COE_SERVICE_SDO_INFO = 0x08

# SDO information service opcodes (ETG.1000.6 5.6.3; SOEM ECT_GET_*)
SDOINFO_GET_OD_LIST_REQ, SDOINFO_GET_OD_LIST_RES = 0x01, 0x02
SDOINFO_GET_OD_REQ, SDOINFO_GET_OD_RES = 0x03, 0x04
SDOINFO_GET_OE_REQ, SDOINFO_GET_OE_RES = 0x05, 0x06
SDOINFO_ERROR = 0x07
SDOINFO_HEADER_SIZE = 6  # CANopen 2 + opcode 1 + reserved 1 + fragments left 2
OBJECT_CODE_VAR, OBJECT_CODE_ARRAY, OBJECT_CODE_RECORD = 0x07, 0x08, 0x09
ACCESS_READ_ALL = 0x0007  # readable in PRE-OP, SAFE-OP, OP
ACCESS_WRITE_PREOP, ACCESS_WRITE_SAFEOP, ACCESS_WRITE_OP = 0x0008, 0x0010, 0x0020
ACCESS_RXPDO_MAPPABLE, ACCESS_TXPDO_MAPPABLE = 0x0040, 0x0080

SDO_UPLOAD_REQUEST = 0x40  # ECT_SDO_UP_REQ (ccs 2)
SDO_UPLOAD_SEGMENT_REQUEST = 0x60  # ECT_SDO_SEG_UP_REQ (ccs 3)
SDO_DOWNLOAD_INIT = 0x20  # ccs 1 (0x21 size indicated, 0x23 expedited)
SDO_DOWNLOAD_SEGMENT = 0x00  # ccs 0
SDO_ABORT = 0x80  # ECT_SDO_ABORT
SDO_COMPLETE_ACCESS = 0x10
SDO_TOGGLE = 0x10

# CoE data types (ETG.1000.6 Table 64)
BOOLEAN, INTEGER8, INTEGER16, INTEGER32 = 0x0001, 0x0002, 0x0003, 0x0004
UNSIGNED8, UNSIGNED16, UNSIGNED32, REAL32 = 0x0005, 0x0006, 0x0007, 0x0008
VISIBLE_STRING, OCTET_STRING, INTEGER64, UNSIGNED64 = 0x0009, 0x000A, 0x0015, 0x001B
PDO_MAPPING_TYPE, IDENTITY_TYPE = 0x0021, 0x0023  # CiA 301 structure types
_NUMERIC = {BOOLEAN: "<B", INTEGER8: "<b", INTEGER16: "<h", INTEGER32: "<i", UNSIGNED8: "<B",
            UNSIGNED16: "<H", UNSIGNED32: "<I", REAL32: "<f", INTEGER64: "<q", UNSIGNED64: "<Q"}

RO, RW, WO = "ro", "rw", "wo"


class SdoAbortCode:
    """SDO abort codes (CiA 301 Table 22, ETG.1000.6 Table 41)."""

    TOGGLE_BIT_NOT_ALTERNATED = 0x05030000
    COMMAND_SPECIFIER_INVALID = 0x05040001
    UNSUPPORTED_ACCESS = 0x06010000
    WRITE_ONLY = 0x06010001
    READ_ONLY = 0x06010002
    SUBINDEX0_MUST_BE_ZERO = 0x06010003  # "subindex cannot be written, SI0 must be 0 for write access"
    OBJECT_DOES_NOT_EXIST = 0x06020000
    CANNOT_BE_MAPPED = 0x06040041
    PDO_LENGTH_EXCEEDED = 0x06040042
    TYPE_LENGTH_MISMATCH = 0x06070010
    TYPE_LENGTH_TOO_HIGH = 0x06070012
    TYPE_LENGTH_TOO_LOW = 0x06070013
    SUBINDEX_DOES_NOT_EXIST = 0x06090011
    VALUE_RANGE_EXCEEDED = 0x06090030
    VALUE_TOO_HIGH = 0x06090031
    VALUE_TOO_LOW = 0x06090032
    GENERAL_ERROR = 0x08000000
    WRONG_DEVICE_STATE = 0x08000022  # "cannot be transferred because of the present device state"


class SdoAbort(Exception):
    """Raised inside the server to answer an SDO with an abort code."""

    def __init__(self, code):
        super().__init__(f"SDO abort 0x{code:08X}")
        self.code = code


@dataclass
class OdEntry:
    """One subindex of the object dictionary.

    ``value`` holds the data unless ``get`` / ``set`` connect it to the device state.
    ``writable_states`` restricts writes to a set of AL states (e.g. PDO mapping: PRE-OP only).
    ``check`` validates a decoded value before it is stored (raise SdoAbort).
    """

    name: str
    data_type: int
    access: str = RO
    value: Any = 0
    pdo_mappable: bool = False
    bit_length: int = 0
    minimum: Optional[float] = None
    maximum: Optional[float] = None
    writable_states: Optional[tuple] = None
    get: Optional[Callable[[], Any]] = None
    set: Optional[Callable[[Any], None]] = None
    check: Optional[Callable[[Any], None]] = None

    def __post_init__(self):
        if not self.bit_length:
            if self.data_type in _NUMERIC:
                self.bit_length = 8 * struct.calcsize(_NUMERIC[self.data_type])
            else:
                self.bit_length = 8 * len(self.value)
        # struct codec of numeric types (None for strings): also used to pack/unpack PDO entries
        self.codec = struct.Struct(_NUMERIC[self.data_type]) if self.data_type in _NUMERIC else None

    def read(self):
        """Current value as bytes."""
        value = self.get() if self.get is not None else self.value
        if self.codec is None:
            return bytes(value)
        return self.codec.pack(value)

    def decode(self, data):
        if self.codec is None:
            if self.data_type == OCTET_STRING and len(data) != self.bit_length // 8:
                raise SdoAbort(SdoAbortCode.TYPE_LENGTH_TOO_HIGH if len(data) > self.bit_length // 8
                               else SdoAbortCode.TYPE_LENGTH_TOO_LOW)
            return bytes(data)
        size = self.codec.size
        if len(data) != size:
            raise SdoAbort(SdoAbortCode.TYPE_LENGTH_TOO_HIGH if len(data) > size else SdoAbortCode.TYPE_LENGTH_TOO_LOW)
        value = self.codec.unpack(bytes(data))[0]
        if self.maximum is not None and value > self.maximum:
            raise SdoAbort(SdoAbortCode.VALUE_TOO_HIGH)
        if self.minimum is not None and value < self.minimum:
            raise SdoAbort(SdoAbortCode.VALUE_TOO_LOW)
        return value

    def write(self, data):
        value = self.decode(data)
        if self.check is not None:
            self.check(value)
        if self.set is not None:
            self.set(value)
        else:
            self.value = value


class ObjectDictionary:
    """index -> {subindex: OdEntry}; the AL state is provided by ``state()`` for write checks."""

    def __init__(self, state=lambda: 0):
        self.objects = {}
        self.state = state

    def add(self, index, entries):
        """Add object ``index`` with ``entries`` = {subindex: OdEntry}."""
        self.objects[index] = dict(entries)

    def entry(self, index, subindex):
        obj = self.objects.get(index)
        if obj is None:
            raise SdoAbort(SdoAbortCode.OBJECT_DOES_NOT_EXIST)
        e = obj.get(subindex)
        if e is None:
            raise SdoAbort(SdoAbortCode.SUBINDEX_DOES_NOT_EXIST)
        return e

    def upload(self, index, subindex):
        e = self.entry(index, subindex)
        if e.access == WO:
            raise SdoAbort(SdoAbortCode.WRITE_ONLY)
        return e.read()

    def download(self, index, subindex, data):
        e = self.entry(index, subindex)
        if e.access == RO:
            raise SdoAbort(SdoAbortCode.READ_ONLY)
        if e.writable_states is not None and self.state() not in e.writable_states:
            raise SdoAbort(SdoAbortCode.WRONG_DEVICE_STATE)
        e.write(data)


class SdoServer:
    """Answers CoE mailboxes of one slave from its ObjectDictionary.

    Parameters
    ----------
    od : ObjectDictionary
    mailbox_size : int
        Size (bytes) of the slave's mailboxes (SM0/SM1 length); limits the data per response.
    """

    def __init__(self, od, mailbox_size):
        self.od = od
        self.mailbox_size = mailbox_size
        self.last_counter = 0
        self.own_counter = 0
        self.upload_state = None  # (index, subindex, data, offset, toggle)
        self.pending_responses = []  # further mailboxes of a fragmented answer, in order
        self.object_names = {}  # index -> object name for SDO information (default: name of subindex 0)
        self.object_types = {}  # index -> (object code, data type) where the default guess is wrong
        self.download_state = None  # (index, subindex, bytearray, size, toggle)
        #: {(index, subindex)}: the next upload of each is executed and its reply lost (fault injection, once)
        self.lost_upload_replies = set()

    def _header(self, length, mbx_type=MBX_TYPE_COE):
        self.own_counter = self.own_counter % 7 + 1
        return MBX_HEADER.pack(length, 0, 0, mbx_type | (self.own_counter << 4))

    def _sdo(self, command, index, subindex, data=b"\x00\x00\x00\x00", service=COE_SERVICE_SDO_RESPONSE):
        body = struct.pack("<HBHB", service << 12, command, index, subindex) + data
        return self._header(len(body)) + body

    def _abort(self, index, subindex, code):
        # an abort travels as an SDO *request* (CANopen abort domain transfer); SOEM recognises it
        # by the command byte 0x80 only when the response check (service 3) fails
        return self._sdo(SDO_ABORT, index, subindex, struct.pack("<I", code), service=COE_SERVICE_SDO_REQUEST)

    def emergency(self, error_code, error_register, data=b"\x00" * 5):
        """Build an emergency mailbox (CoE service 1) for ``error_code`` (0x603F value)."""
        body = struct.pack("<HHB", COE_SERVICE_EMERGENCY << 12, error_code, error_register) + data[:5].ljust(5, b"\x00")
        return self._header(len(body)) + body

    def handle(self, mailbox):
        """Process one mailbox written by the master; return the response bytes or None."""
        length, _address, _channel, type_cnt = MBX_HEADER.unpack_from(mailbox, 0)
        counter = (type_cnt >> 4) & 0x07
        if counter and counter == self.last_counter:
            return None  # repeated mailbox (master retry): already executed
        self.last_counter = counter
        if type_cnt & 0x0F != MBX_TYPE_COE:
            body = struct.pack("<HH", 0x0001, MBX_ERROR_UNSUPPORTED_PROTOCOL)
            return self._header(len(body), MBX_TYPE_ERROR) + body
        coe = struct.unpack_from("<H", mailbox, 6)[0]
        if coe >> 12 == COE_SERVICE_SDO_INFO:
            return self._sdo_info(mailbox, length)
        if coe >> 12 != COE_SERVICE_SDO_REQUEST:
            body = struct.pack("<HH", 0x0001, MBX_ERROR_SERVICE_NOT_SUPPORTED)
            return self._header(len(body), MBX_TYPE_ERROR) + body
        data_len = length - 2  # bytes after the CANopen header
        command = mailbox[8]
        index, subindex = struct.unpack_from("<HB", mailbox, 9)
        ccs = command & 0xE0
        try:
            if ccs == SDO_UPLOAD_REQUEST:
                self.download_state = None
                reply = self._upload_init(command, index, subindex)
                if (index, subindex) in self.lost_upload_replies:
                    self.lost_upload_replies.discard((index, subindex))
                    return None  # executed; its reply lost on the way back (injected)
                return reply
            if ccs == SDO_UPLOAD_SEGMENT_REQUEST:
                return self._upload_segment(command)
            if ccs == SDO_DOWNLOAD_INIT:
                self.upload_state = None
                return self._download_init(command, index, subindex, mailbox, data_len)
            if ccs == SDO_DOWNLOAD_SEGMENT:
                return self._download_segment(command, mailbox, data_len)
            if ccs == SDO_ABORT:
                self.upload_state = self.download_state = None
                return None
            raise SdoAbort(SdoAbortCode.COMMAND_SPECIFIER_INVALID)
        except SdoAbort as abort:
            self.upload_state = self.download_state = None
            return self._abort(index, subindex, abort.code)

    # ---------------------------------------------------------------- SDO information
    def _info(self, opcode, payload, fragments_left=0):
        body = struct.pack("<HBBH", COE_SERVICE_SDO_INFO << 12, opcode, 0, fragments_left) + payload
        return self._header(len(body)) + body

    def _sdo_info(self, mailbox, length):
        """Answer an SDO information request; the object list may need several mailboxes, the
        first is returned and the others come back through :attr:`pending_responses`."""
        opcode = mailbox[8] & 0x7F
        od = self.od.objects
        try:
            if opcode == SDOINFO_GET_OD_LIST_REQ:
                list_type = struct.unpack_from("<H", mailbox, 12)[0]
                if list_type != 0x01:  # only "all objects"
                    raise SdoAbort(SdoAbortCode.UNSUPPORTED_ACCESS)
                words = [list_type] + sorted(od)
                per_mailbox = (self.mailbox_size - MBX_HEADER_SIZE - SDOINFO_HEADER_SIZE) // 2
                chunks = [words[i:i + per_mailbox] for i in range(0, len(words), per_mailbox)]
                responses = [self._info(SDOINFO_GET_OD_LIST_RES | (0x80 if k < len(chunks) - 1 else 0),
                                        struct.pack(f"<{len(c)}H", *c), len(chunks) - 1 - k)
                             for k, c in enumerate(chunks)]
                self.pending_responses.extend(responses[1:])
                return responses[0]
            if opcode == SDOINFO_GET_OD_REQ:
                index = struct.unpack_from("<H", mailbox, 12)[0]
                obj = od.get(index)
                if obj is None:
                    raise SdoAbort(SdoAbortCode.OBJECT_DOES_NOT_EXIST)
                max_sub = max(obj)
                first = obj[0] if 0 in obj else next(iter(obj.values()))
                if index in self.object_types:
                    code, dtype = self.object_types[index]
                elif len(obj) == 1 and 0 in obj:
                    code, dtype = OBJECT_CODE_VAR, first.data_type
                else:
                    types = {e.data_type for sub, e in obj.items() if sub}
                    code = OBJECT_CODE_ARRAY if len(types) == 1 else OBJECT_CODE_RECORD
                    dtype = types.pop() if code == OBJECT_CODE_ARRAY else 0x0000  # no structure type defined
                name = self.object_names.get(index, first.name).encode("ascii")
                return self._info(SDOINFO_GET_OD_RES, struct.pack("<HHBB", index, dtype, max_sub, code) + name)
            if opcode == SDOINFO_GET_OE_REQ:
                index, subindex, value_info = struct.unpack_from("<HBB", mailbox, 12)
                e = self.od.entry(index, subindex)
                access = 0
                if e.access != WO:
                    access |= ACCESS_READ_ALL
                if e.access != RO:
                    states = e.writable_states
                    access |= ACCESS_WRITE_PREOP if states is None or 2 in states else 0
                    access |= ACCESS_WRITE_SAFEOP if states is None or 4 in states else 0
                    access |= ACCESS_WRITE_OP if states is None or 8 in states else 0
                if e.pdo_mappable:
                    access |= ACCESS_TXPDO_MAPPABLE | (ACCESS_RXPDO_MAPPABLE if e.access != RO else 0)
                payload = struct.pack("<HBBHHH", index, subindex, value_info, e.data_type, e.bit_length, access)
                return self._info(SDOINFO_GET_OE_RES, payload + e.name.encode("ascii"))
            raise SdoAbort(SdoAbortCode.COMMAND_SPECIFIER_INVALID)
        except SdoAbort as abort:
            return self._info(SDOINFO_ERROR, struct.pack("<I", abort.code))

    # ---------------------------------------------------------------- upload
    def _upload_init(self, command, index, subindex):
        if command & SDO_COMPLETE_ACCESS:
            raise SdoAbort(SdoAbortCode.UNSUPPORTED_ACCESS)
        data = self.od.upload(index, subindex)
        n = len(data)
        if 0 < n <= 4:
            return self._sdo(0x43 | ((4 - n) << 2), index, subindex, data.ljust(4, b"\x00"))
        first = self.mailbox_size - MBX_HEADER_SIZE - 10  # CoE 2 + cmd 1 + idx 3 + size 4
        if n <= first:
            return self._sdo(0x41, index, subindex, struct.pack("<I", n) + data)
        self.upload_state = (index, subindex, data, first, 0x00)
        return self._sdo(0x41, index, subindex, struct.pack("<I", n) + data[:first])

    def _upload_segment(self, command):
        if self.upload_state is None:
            raise SdoAbort(SdoAbortCode.COMMAND_SPECIFIER_INVALID)
        index, subindex, data, offset, toggle = self.upload_state
        if command & SDO_TOGGLE != toggle:
            raise SdoAbort(SdoAbortCode.TOGGLE_BIT_NOT_ALTERNATED)
        per_segment = self.mailbox_size - MBX_HEADER_SIZE - 3  # CoE 2 + cmd 1
        chunk = data[offset:offset + per_segment]
        offset += len(chunk)
        last = offset >= len(data)
        cmd = toggle | (0x01 if last else 0x00)
        if last and len(chunk) < 7:
            cmd |= (7 - len(chunk)) << 1
            chunk = chunk.ljust(7, b"\x00")
        self.upload_state = None if last else (index, subindex, data, offset, toggle ^ SDO_TOGGLE)
        body = struct.pack("<HB", COE_SERVICE_SDO_RESPONSE << 12, cmd) + chunk
        return self._header(len(body)) + body

    # ---------------------------------------------------------------- download
    def _download_init(self, command, index, subindex, mailbox, data_len):
        if command & SDO_COMPLETE_ACCESS:
            raise SdoAbort(SdoAbortCode.UNSUPPORTED_ACCESS)
        if command & 0x02:  # expedited
            n = 4 - ((command >> 2) & 0x03) if command & 0x01 else 4
            self.od.download(index, subindex, mailbox[12:12 + n])
            return self._sdo(0x60, index, subindex)
        size = struct.unpack_from("<I", mailbox, 12)[0]
        in_frame = data_len - 8  # cmd 1 + index 3 + size 4
        if size <= in_frame:
            self.od.download(index, subindex, mailbox[16:16 + size])
            return self._sdo(0x60, index, subindex)
        entry = self.od.entry(index, subindex)  # fail early on unknown objects
        if entry.access == RO:
            raise SdoAbort(SdoAbortCode.READ_ONLY)
        self.download_state = (index, subindex, bytearray(mailbox[16:16 + in_frame]), size, 0x00)
        return self._sdo(0x60, index, subindex)

    def _download_segment(self, command, mailbox, data_len):
        if self.download_state is None:
            raise SdoAbort(SdoAbortCode.COMMAND_SPECIFIER_INVALID)
        index, subindex, buf, size, toggle = self.download_state
        if command & SDO_TOGGLE != toggle:
            raise SdoAbort(SdoAbortCode.TOGGLE_BIT_NOT_ALTERNATED)
        n = data_len - 1
        if command & 0x01 and n == 7:
            n -= (command >> 1) & 0x07
        buf += mailbox[9:9 + n]
        if command & 0x01:
            self.download_state = None
            if len(buf) != size:
                raise SdoAbort(SdoAbortCode.TYPE_LENGTH_MISMATCH)
            self.od.download(index, subindex, bytes(buf))
        else:
            self.download_state = (index, subindex, buf, size, toggle ^ SDO_TOGGLE)
        body = struct.pack("<HB", COE_SERVICE_SDO_RESPONSE << 12, 0x20 | toggle) + b"\x00" * 7
        return self._header(len(body)) + body
