"""The A465 CAN bridge firmware: the portable protocol engine (core/), its host unit tests (tests/)
and the board ports (boards/). Installed as ailc_hw.firmware so that the emulator's
``--bridge firmware`` finds the C sources of the core after a plain ``pip install``."""
