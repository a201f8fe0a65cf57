"""One veth pair per test, named uniquely so tests and benches can run side by side without a lock.

``with veth_pair("vdrv") as pair:`` creates ``<prefix><tag>m`` (the master end, opened like a NIC)
and ``<prefix><tag>s`` (the slave end, where the virtual drives listen), and removes both on exit,
also when the body raises. The tag is the process id and a per-process counter, so names never
collide with another process or with the fixed names of the rostests (``ecatrt0m``, ``demoecm``).
Needs root (CAP_NET_ADMIN).
"""
import contextlib
import itertools
import os

from industrial_motion.ethercat.virtual import veth

_serial = itertools.count(1)


def unique_names(prefix):
    """(master_if, slave_if) names not used by any other process: prefix + pid + counter."""
    if not 1 <= len(prefix) <= 5:
        raise ValueError(f"veth prefix {prefix!r} must be 1..5 characters (interface names hold 15)")
    tag = f"{os.getpid() % 100000:05d}{next(_serial) % 100:02d}"
    return f"{prefix}{tag}m", f"{prefix}{tag}s"


@contextlib.contextmanager
def veth_pair(prefix, netns=None):
    """Create a uniquely named veth pair (slave end in ``netns`` if given); yield the VethPair."""
    master_if, slave_if = unique_names(prefix)
    pair = veth.create(master_if, slave_if, netns=netns)
    try:
        yield pair
    finally:
        veth.remove(pair)
