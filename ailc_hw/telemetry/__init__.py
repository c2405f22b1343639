"""Telemetry off the control thread: a shared-memory ring the cycle writes one row into, and a
separate process that drains it into one MCAP file per trial and, optionally, the Rerun viewer."""
