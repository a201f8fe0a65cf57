"""``config/virtual_drives.yaml``: the virtual drives of a bus, in line order."""
from .description import DriveDescription, ServoParameters

DEFAULT_VENDOR_ID = 0x56445256  # "VDRV": not an ETG-assigned vendor id
DEFAULT_PRODUCT_CODE = 0x00000402
DEFAULT_REVISION = 0x00010000


def load_drive_descriptions(path):
    """Read ``config/virtual_drives.yaml`` into a list of DriveDescription.

    Keys under ``virtual_drives``: ``slave_count``, ``vendor_id``, ``product_code``, ``revision``,
    ``serial_base``, ``name_format`` (``{n}`` = position 1..N), ``servo`` (ServoParameters fields,
    SI units) and optional ``slaves`` (list of per-position overrides: ``name``, ``serial``,
    ``initial_position`` rad, ``servo`` fields).
    """
    import yaml

    with open(path) as f:
        doc = yaml.safe_load(f)
    cfg = doc.get("virtual_drives", doc)
    count = int(cfg.get("slave_count", 6))
    if not 1 <= count <= 64:
        raise ValueError(f"{path}: slave_count = {count}, expected 1..64")
    servo_defaults = dict(cfg.get("servo", {}))
    fields = set(ServoParameters.__dataclass_fields__)
    unknown = set(servo_defaults) - fields
    if unknown:
        raise ValueError(f"{path}: unknown servo parameters {sorted(unknown)}, expected {sorted(fields)}")
    overrides = list(cfg.get("slaves", []) or [])
    drives = []
    for i in range(count):
        o = dict(overrides[i]) if i < len(overrides) else {}
        servo = dict(servo_defaults)
        servo.update(o.get("servo", {}))
        drives.append(DriveDescription(
            name=str(o.get("name", cfg.get("name_format", "VD402 CSP servo").format(n=i + 1))),
            vendor_id=int(cfg.get("vendor_id", DEFAULT_VENDOR_ID)),
            product_code=int(cfg.get("product_code", DEFAULT_PRODUCT_CODE)),
            revision=int(cfg.get("revision", DEFAULT_REVISION)),
            serial=int(o.get("serial", int(cfg.get("serial_base", 1000)) + i + 1)),
            servo=ServoParameters(**servo),
            initial_position=float(o.get("initial_position", 0.0))))
    return drives
