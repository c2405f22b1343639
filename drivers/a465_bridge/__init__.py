"""The A465 CAN bridge, protocol v1 (shared/spec/a465-can-bridge-v1.md): the host driver."""
