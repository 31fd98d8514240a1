"""Sweeps: TOML specs, the controller and terrain registry, planning, the chunk store, maps, the CLI."""
