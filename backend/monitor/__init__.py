"""Canister monitoring: telemetry to the store, alarm rules, dives, and live pushes to browsers."""
