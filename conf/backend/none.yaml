# Perfect tracking (windplan.flight.NullBackend): the vehicle is exactly on the plan; the reference
# for scoring, zero displacement.
_target_: windplan.flight.NullBackend
log_rate_hz: ${log_rate_hz}
geofence_margin_m: ${geofence_margin_m}
