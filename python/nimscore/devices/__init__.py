"""Device drivers. Each device has a pure protocol module (bytes in, objects out,
no I/O) and a driver that only moves bytes through a pyserial port."""
