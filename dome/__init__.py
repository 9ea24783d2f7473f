"""Light-dome acquisition: serial protocol, driver, firmware simulator, capture, RAW development."""

from dome.errors import DomeError

__all__ = ["DomeError"]
