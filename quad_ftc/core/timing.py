"""Tick timing shared by the offline runner and the node graph.

Time is counted in integer nanoseconds, as ROS stamps are, and converted to seconds in one
place: a controller in another process recovers exactly the same float from the stamp of
the state message as the offline runner computes from the tick index.
"""

NS_PER_S = 1_000_000_000


def period_ns(rate_hz):
    """Return the period of ``rate_hz`` in whole ns; the rate must divide 1 s exactly."""
    period = NS_PER_S / rate_hz
    if not 1.0 <= period <= 1e18:   # 1 GHz to 30 years: beyond, no int64 stamp holds it
        raise ValueError(f'rate {rate_hz:g} Hz has a period outside 1 ns to 1e18 ns')
    if abs(period - round(period)) > 1e-6:
        raise ValueError(f'rate {rate_hz:g} Hz has no whole-nanosecond period')
    return round(period)


def is_position_tick(t_ns, tick_period_ns, position_every):
    """Tell whether the tick stamped ``t_ns`` runs the position loop (every Nth tick)."""
    return (t_ns // tick_period_ns) % position_every == 0


def stamp_to_s(stamp_ns):
    """Seconds from a nanosecond stamp (the only conversion used anywhere)."""
    return stamp_ns / NS_PER_S
