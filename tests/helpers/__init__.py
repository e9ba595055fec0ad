"""Test helpers shared by tests/appliance and tests/molt_core (fixtures, fake parts, drawn scenes)."""
