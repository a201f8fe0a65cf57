"""SII EEPROM image (ETG.2010) built from a slave description.

Layout read by SOEM (``ecx_config_init``, ``ecx_siifind``, ``ecx_siiSM``, ``ecx_siiFMMU``,
``ecx_siiPDO``, ``ecx_siistring``), word addresses:

* 0x0000-0x0007 ESC configuration area (0x0004 configured station alias, 0x0007 CRC-8 checksum)
* 0x0008 vendor id, 0x000A product code, 0x000C revision, 0x000E serial number (UDINT each)
* 0x0018 standard receive mailbox offset/size, 0x001A send mailbox offset/size,
  0x001C mailbox protocols (0x0004 = CoE)
* 0x003E EEPROM size in KiBit - 1 (ETG.2010 Table 2: 15 = 16 KiBit = 2048 bytes), 0x003F version (1)
* 0x0040 categories: type (WORD), length in words (WORD), data; the list ends with 0xFFFF.
  Strings (10), General (30), FMMU (40), SyncManager (41), TxPDO (50), RxPDO (51).
"""
import struct
from dataclasses import dataclass, field
from typing import Tuple

SII_VENDOR_ID = 0x0008  # word address (SOEM ECT_SII_MANUF)
SII_PRODUCT_CODE = 0x000A  # ECT_SII_ID
SII_REVISION = 0x000C  # ECT_SII_REV
SII_SERIAL = 0x000E
SII_RX_MAILBOX = 0x0018  # ECT_SII_RXMBXADR
SII_TX_MAILBOX = 0x001A  # ECT_SII_TXMBXADR
SII_MAILBOX_PROTOCOL = 0x001C  # ECT_SII_MBXPROTO
SII_SIZE = 0x003E
SII_VERSION = 0x003F
SII_CATEGORY_START = 0x0040  # ECT_SII_START

SII_CATEGORY_STRINGS = 10
SII_CATEGORY_GENERAL = 30
SII_CATEGORY_FMMU = 40
SII_CATEGORY_SM = 41
SII_CATEGORY_TXPDO = 50
SII_CATEGORY_RXPDO = 51
SII_CATEGORY_END = 0xFFFF

MAILBOX_PROTOCOL_COE = 0x0004
COE_DETAIL_SDO = 0x01  # ECT_COEDET_SDO
COE_DETAIL_SDO_INFO = 0x02  # ECT_COEDET_SDOINFO
COE_DETAIL_PDO_ASSIGN = 0x04  # ECT_COEDET_PDOASSIGN
COE_DETAIL_PDO_CONFIG = 0x08  # ECT_COEDET_PDOCONFIG

FMMU_USAGE_OUTPUTS = 1
FMMU_USAGE_INPUTS = 2
FMMU_USAGE_MBX_STATE = 3

SM_TYPE_MAILBOX_OUT = 1  # master -> slave
SM_TYPE_MAILBOX_IN = 2
SM_TYPE_OUTPUTS = 3
SM_TYPE_INPUTS = 4

EEPROM_SIZE_BYTES = 2048  # 16 kbit EEPROM


@dataclass(frozen=True)
class SyncManagerDescription:
    """One SM entry of the SII SM category (and of the ESC's default configuration)."""

    start: int  # physical start address, byte
    length: int  # bytes (0 for process data SMs sized by the PDO mapping)
    control: int  # 0x0804 control byte
    enable: int  # 0x0806 activate byte
    sm_type: int  # SM_TYPE_*


@dataclass(frozen=True)
class PdoEntryDescription:
    index: int
    subindex: int
    bit_length: int
    data_type: int = 0
    name_index: int = 0


@dataclass(frozen=True)
class PdoDescription:
    index: int  # 0x1600.. (RxPDO) or 0x1A00.. (TxPDO)
    sync_manager: int
    entries: Tuple[PdoEntryDescription, ...]


@dataclass(frozen=True)
class SiiDescription:
    """What the EEPROM of a slave says about it."""

    vendor_id: int
    product_code: int
    revision: int
    serial: int
    name: str  # string 1: SOEM's slave name
    group: str = "Drive"
    order: str = ""
    station_alias: int = 0
    rx_mailbox: Tuple[int, int] = (0x1000, 128)  # (offset, size): master -> slave, SM0
    tx_mailbox: Tuple[int, int] = (0x1080, 128)  # slave -> master, SM1
    coe_details: int = COE_DETAIL_SDO | COE_DETAIL_SDO_INFO | COE_DETAIL_PDO_ASSIGN | COE_DETAIL_PDO_CONFIG
    sync_managers: Tuple[SyncManagerDescription, ...] = ()
    fmmu_usage: Tuple[int, ...] = (FMMU_USAGE_OUTPUTS, FMMU_USAGE_INPUTS, FMMU_USAGE_MBX_STATE)
    rx_pdos: Tuple[PdoDescription, ...] = ()
    tx_pdos: Tuple[PdoDescription, ...] = ()
    ebus_current_ma: int = 0
    extra_strings: Tuple[str, ...] = field(default=())


def sii_crc8(data):
    """CRC-8 of the ESC configuration area (polynomial x^8 + x^2 + x + 1, initial 0xFF)."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def _category(cat_type, payload):
    if len(payload) % 2:
        payload += b"\x00"
    return struct.pack("<HH", cat_type, len(payload) // 2) + payload


def build_sii_image(desc):
    """Return the EEPROM image (bytes, EEPROM_SIZE_BYTES long, 0xFF padded) of ``desc``."""
    img = bytearray(b"\x00" * (SII_CATEGORY_START * 2))
    struct.pack_into("<HHHHH", img, 0, 0x0C05, 0x0000, 0x0000, 0x0000, desc.station_alias)
    img[14] = sii_crc8(img[0:14])
    struct.pack_into("<IIII", img, SII_VENDOR_ID * 2, desc.vendor_id, desc.product_code,
                     desc.revision, desc.serial)
    struct.pack_into("<HHHH", img, SII_RX_MAILBOX * 2, desc.rx_mailbox[0], desc.rx_mailbox[1],
                     desc.tx_mailbox[0], desc.tx_mailbox[1])
    struct.pack_into("<H", img, SII_MAILBOX_PROTOCOL * 2, MAILBOX_PROTOCOL_COE)
    struct.pack_into("<HH", img, SII_SIZE * 2, EEPROM_SIZE_BYTES * 8 // 1024 - 1, 1)

    strings = [desc.name, desc.group, desc.order or desc.name] + list(desc.extra_strings)
    payload = bytes([len(strings)])
    for s in strings:
        raw = s.encode("ascii")[:255]
        payload += bytes([len(raw)]) + raw
    cats = [_category(SII_CATEGORY_STRINGS, payload)]

    general = bytearray(32)
    general[0] = 2  # group string index
    general[1] = 0  # image
    general[2] = 3  # order string index
    general[3] = 1  # name string index
    general[5] = desc.coe_details
    general[11] = 0x00  # flags: LRW allowed
    struct.pack_into("<h", general, 12, desc.ebus_current_ma)
    general[14] = 0x02  # physical ports: 0 = MII/Y, 1 = MII/Y (nibbles)
    cats.append(_category(SII_CATEGORY_GENERAL, bytes(general)))

    cats.append(_category(SII_CATEGORY_FMMU, bytes(desc.fmmu_usage)))

    sms = b"".join(struct.pack("<HHBBBB", sm.start, sm.length, sm.control, 0, sm.enable, sm.sm_type)
                   for sm in desc.sync_managers)
    cats.append(_category(SII_CATEGORY_SM, sms))

    for cat_type, pdos in ((SII_CATEGORY_TXPDO, desc.tx_pdos), (SII_CATEGORY_RXPDO, desc.rx_pdos)):
        payload = b""
        for pdo in pdos:
            payload += struct.pack("<HBBBBH", pdo.index, len(pdo.entries), pdo.sync_manager, 0, 0, 0)
            for e in pdo.entries:
                payload += struct.pack("<HBBBBH", e.index, e.subindex, e.name_index, e.data_type,
                                       e.bit_length, 0)
        if payload:
            cats.append(_category(cat_type, payload))

    for cat in cats:
        img += cat
    img += struct.pack("<H", SII_CATEGORY_END)
    if len(img) > EEPROM_SIZE_BYTES:
        raise ValueError(f"SII image of {desc.name!r} is {len(img)} bytes, EEPROM holds {EEPROM_SIZE_BYTES}")
    return bytes(img.ljust(EEPROM_SIZE_BYTES, b"\xff"))
