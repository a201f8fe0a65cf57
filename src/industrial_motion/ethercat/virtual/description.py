"""What a virtual drive is: its servo model (SI units) and identity, and the SII it derives from them."""
import math
from dataclasses import dataclass

from .objects import (CONTROLWORD, ERROR_CODE, FOLLOWING_ERROR_ACTUAL, MAILBOX_SIZE, MODES_OF_OPERATION, MODES_OF_OPERATION_DISPLAY, POSITION_ACTUAL_VALUE, RXPDO_MAPPING, SM0_MAILBOX_OUT_START, SM1_MAILBOX_IN_START, SM2_OUTPUTS_START, SM3_INPUTS_START, STATUSWORD, TARGET_POSITION, TXPDO_MAPPING, VELOCITY_ACTUAL_VALUE)
from .sii import (PdoDescription, PdoEntryDescription, SiiDescription, SyncManagerDescription, SM_TYPE_INPUTS,
                  SM_TYPE_MAILBOX_IN, SM_TYPE_MAILBOX_OUT, SM_TYPE_OUTPUTS)


@dataclass(frozen=True)
class ServoParameters:
    """Servo model and encoder of one axis (SI at the joint side).

    Attributes
    ----------
    counts_per_revolution : int
        Encoder increments per motor revolution (0x608F:01).
    gear_ratio : float
        Motor revolutions per joint revolution (0x6091:01 / 0x6091:02).
    bandwidth_hz : float
        Position loop bandwidth, Hz (K_p = 2 pi f).
    max_velocity : float
        Joint velocity limit, rad/s (0x607F in counts/s).
    max_acceleration : float
        Joint acceleration limit, rad/s^2 (0x60C5 in counts/s^2).
    quick_stop_deceleration : float
        rad/s^2 (0x6085).
    velocity_feedforward : float
        Velocity feed-forward gain k_ff, 0..1.
    following_error_window : float
        rad (0x6065 in counts).
    following_error_timeout : float
        s (0x6066 in ms).
    """

    counts_per_revolution: int = 1 << 20
    gear_ratio: float = 100.0
    bandwidth_hz: float = 20.0
    max_velocity: float = 3.0
    max_acceleration: float = 30.0
    quick_stop_deceleration: float = 30.0
    velocity_feedforward: float = 0.0
    following_error_window: float = 0.05
    following_error_timeout: float = 0.010

    @property
    def counts_per_rad(self):
        """Encoder counts per joint radian."""
        return self.counts_per_revolution * self.gear_ratio / (2.0 * math.pi)


@dataclass(frozen=True)
class DriveDescription:
    """Identity and model of one virtual drive."""

    name: str
    vendor_id: int
    product_code: int
    revision: int
    serial: int
    servo: ServoParameters
    initial_position: float = 0.0  # rad, joint side

    def sii(self):
        """SII description: mailboxes at 0x1000/0x1080 (128 bytes), outputs 0x1100, inputs 0x1180."""
        return SiiDescription(
            vendor_id=self.vendor_id, product_code=self.product_code, revision=self.revision,
            serial=self.serial, name=self.name, group="Drive", order=self.name,
            rx_mailbox=(SM0_MAILBOX_OUT_START, MAILBOX_SIZE), tx_mailbox=(SM1_MAILBOX_IN_START, MAILBOX_SIZE),
            sync_managers=(
                SyncManagerDescription(SM0_MAILBOX_OUT_START, MAILBOX_SIZE, 0x26, 0x01, SM_TYPE_MAILBOX_OUT),
                SyncManagerDescription(SM1_MAILBOX_IN_START, MAILBOX_SIZE, 0x22, 0x01, SM_TYPE_MAILBOX_IN),
                SyncManagerDescription(SM2_OUTPUTS_START, 0, 0x64, 0x01, SM_TYPE_OUTPUTS),
                SyncManagerDescription(SM3_INPUTS_START, 0, 0x20, 0x01, SM_TYPE_INPUTS),
            ),
            rx_pdos=(PdoDescription(RXPDO_MAPPING, 2, tuple(PdoEntryDescription(i, s, b) for i, s, b in DEFAULT_RXPDO)),),
            tx_pdos=(PdoDescription(TXPDO_MAPPING, 3, tuple(PdoEntryDescription(i, s, b) for i, s, b in DEFAULT_TXPDO)),),
        )


DEFAULT_RXPDO = ((CONTROLWORD, 0, 16), (TARGET_POSITION, 0, 32), (MODES_OF_OPERATION, 0, 8))
DEFAULT_TXPDO = ((STATUSWORD, 0, 16), (POSITION_ACTUAL_VALUE, 0, 32), (VELOCITY_ACTUAL_VALUE, 0, 32),
                 (FOLLOWING_ERROR_ACTUAL, 0, 32), (ERROR_CODE, 0, 16), (MODES_OF_OPERATION_DISPLAY, 0, 8))
