"""Real hardware behind the HAL (the CAN bridge of shared/spec/a465-can-bridge-v1.md)."""
