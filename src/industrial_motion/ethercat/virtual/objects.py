"""Object dictionary indices and codes of the virtual CiA 402 drive (CiA 301, CiA 402-2, ETG.1020).

SyncManager buffer addresses in the ESC process RAM, object indices, modes, error codes
(0x603F), the power state machine's states with their statusword patterns (CiA 402-2 Table 30)
and controlword commands (Table 29), and the PDO mapping objects 0x1600 / 0x1A00.
"""

# --- SyncManager buffers in the ESC process RAM (ETG.1000.4 SM0-SM3), start address / bytes ---
SM0_MAILBOX_OUT_START = 0x1000  # master -> slave mailbox
SM1_MAILBOX_IN_START = 0x1080   # slave -> master mailbox
MAILBOX_SIZE = 128
SM2_OUTPUTS_START = 0x1100      # RxPDO (outputs of the master), buffered
SM3_INPUTS_START = 0x1180       # TxPDO (inputs of the master), buffered

# --- object indices (CiA 301 / CiA 402) -------------------------------------------------------
DEVICE_TYPE = 0x1000
ERROR_REGISTER = 0x1001
DEVICE_NAME = 0x1008
HARDWARE_VERSION = 0x1009
SOFTWARE_VERSION = 0x100A
IDENTITY = 0x1018
RXPDO_MAPPING = 0x1600
TXPDO_MAPPING = 0x1A00
SM_COMM_TYPE = 0x1C00
RXPDO_ASSIGN = 0x1C12
TXPDO_ASSIGN = 0x1C13
SM_OUTPUT_PARAMETER = 0x1C32
SERVO_MODEL_DESCRIPTION = 0x2001  # manufacturer specific: text of the servo model parameters
SCRATCH_BUFFER = 0x2002  # manufacturer specific: 200-byte read/write buffer (segmented SDO)
ABORT_CONNECTION_OPTION = 0x6007
ERROR_CODE = 0x603F
CONTROLWORD = 0x6040
STATUSWORD = 0x6041
QUICK_STOP_OPTION = 0x605A
MODES_OF_OPERATION = 0x6060
MODES_OF_OPERATION_DISPLAY = 0x6061
POSITION_ACTUAL_VALUE = 0x6064
FOLLOWING_ERROR_WINDOW = 0x6065
FOLLOWING_ERROR_TIMEOUT = 0x6066
VELOCITY_ACTUAL_VALUE = 0x606C
TARGET_POSITION = 0x607A
MAX_PROFILE_VELOCITY = 0x607F
QUICK_STOP_DECELERATION = 0x6085
POSITION_ENCODER_RESOLUTION = 0x608F
GEAR_RATIO = 0x6091
INTERPOLATION_TIME_PERIOD = 0x60C2
MAX_ACCELERATION = 0x60C5
FOLLOWING_ERROR_ACTUAL = 0x60F4
SUPPORTED_DRIVE_MODES = 0x6502

OBJECT_NAMES = {IDENTITY: "Identity object", RXPDO_MAPPING: "RxPDO 1 mapping", TXPDO_MAPPING: "TxPDO 1 mapping",
                SM_COMM_TYPE: "Sync manager communication type", RXPDO_ASSIGN: "Sync manager 2 PDO assignment",
                TXPDO_ASSIGN: "Sync manager 3 PDO assignment", SM_OUTPUT_PARAMETER: "Sync manager 2 parameter",
                POSITION_ENCODER_RESOLUTION: "Position encoder resolution", GEAR_RATIO: "Gear ratio",
                INTERPOLATION_TIME_PERIOD: "Interpolation time period"}

DEVICE_TYPE_SERVO = 0x00020192  # CiA 402 profile (0x192), servo drive (0x0002)
MODE_NONE = 0
MODE_CSP = 8
SUPPORTED_MODES_CSP = 0x00000080  # 0x6502 bit 7: cyclic synchronous position
SYNC_MODE_FREE_RUN = 0x0000  # 0x1C32:01 values (ETG.1020)
SYNC_MODE_SM2 = 0x0001
SYNC_MODE_DC_SYNC0 = 0x0002

MAX_PDO_ENTRIES = 8
MAX_PDO_BYTES = 32

# --- CiA 402 error codes (0x603F) ---------------------------------------------------------------
ERROR_FOLLOWING = 0x8611  # CiA 402: following error (position control)
ERROR_REFERENCE_LIMIT = 0x8612  # CiA 402: reference limit (CSP target step beyond the velocity limit)
ERROR_COMMUNICATION = 0x8130  # CiA 301: life guard / heartbeat error (process data lost)
ERROR_REGISTER_GENERIC = 0x01
ERROR_REGISTER_COMMUNICATION = 0x10


class Cia402State:
    """Power state machine states (CiA 402-2 Figure 6)."""

    NOT_READY_TO_SWITCH_ON = "NOT_READY_TO_SWITCH_ON"
    SWITCH_ON_DISABLED = "SWITCH_ON_DISABLED"
    READY_TO_SWITCH_ON = "READY_TO_SWITCH_ON"
    SWITCHED_ON = "SWITCHED_ON"
    OPERATION_ENABLED = "OPERATION_ENABLED"
    QUICK_STOP_ACTIVE = "QUICK_STOP_ACTIVE"
    FAULT_REACTION_ACTIVE = "FAULT_REACTION_ACTIVE"
    FAULT = "FAULT"


# statusword bits 0-3, 5, 6 per state (Table 30); bit 4 "voltage enabled" added when powered
STATUSWORD_PATTERN = {
    Cia402State.NOT_READY_TO_SWITCH_ON: 0x0000,
    Cia402State.SWITCH_ON_DISABLED: 0x0040,
    Cia402State.READY_TO_SWITCH_ON: 0x0021,
    Cia402State.SWITCHED_ON: 0x0023,
    Cia402State.OPERATION_ENABLED: 0x0027,
    Cia402State.QUICK_STOP_ACTIVE: 0x0007,
    Cia402State.FAULT_REACTION_ACTIVE: 0x000F,
    Cia402State.FAULT: 0x0008,
}
SW_VOLTAGE_ENABLED = 0x0010
SW_WARNING = 0x0080
SW_REMOTE = 0x0200
SW_TARGET_REACHED = 0x0400
SW_INTERNAL_LIMIT = 0x0800
SW_DRIVE_FOLLOWS_COMMAND = 0x1000  # CSP bit 12
SW_FOLLOWING_ERROR = 0x2000  # CSP bit 13
CW_FAULT_RESET = 0x0080


class ControlCommand:
    """Controlword commands (CiA 402-2 Table 29) as (mask, value)."""

    SHUTDOWN = (0x0087, 0x0006)
    SWITCH_ON = (0x008F, 0x0007)
    SWITCH_ON_ENABLE_OPERATION = (0x008F, 0x000F)
    DISABLE_VOLTAGE = (0x0082, 0x0000)
    QUICK_STOP = (0x0086, 0x0002)
    DISABLE_OPERATION = (0x008F, 0x0007)
    ENABLE_OPERATION = (0x008F, 0x000F)
    FAULT_RESET = (0x0080, 0x0080)


class PdoMapping:
    """A PDO mapping object (0x1600 / 0x1A00) and its assignment count (0x1C12:00 / 0x1C13:00).

    CiA 301 re-mapping: write subindex 0 = 0, write the entries (held in ``pending``), then write
    subindex 0 = n to validate and activate them.
    """

    def __init__(self, entries):
        self.entries = entries  # [(index, subindex, bit_length)]
        self.pending = {}
        self.assigned = 1

    def active(self):
        """Entries of the process image (none when the PDO is not assigned)."""
        return self.entries if self.assigned else ()
