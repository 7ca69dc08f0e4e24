"""Control laws: the PID position loop (eq. 32-33) and NASMC / MASMC attitude laws."""
