"""Sources and sinks: MCAP recordings, calibration files, Rerun logging."""
