# Sources: docs/bridge-protocol.md (v1.2, normative: frames, pairing, states, watchdog,
# host and bridge obligations); configs/a465-bridge.dbc (layout); firmware/core/bridge.c (the
# reference engine it is checked against, frame for frame)
"""An independent A465 CAN bridge peer: its own process, the wall clock, a cross-process bus.

Written only from docs/bridge-protocol.md (v1.1, plus the stricter v1.2 bridge rules),
configs/a465-bridge.dbc, python-can's documentation and source, and the Lawicel CAN232 manual;
never from the project's own emulators or driver. See docs/bridge-peer.md.
"""

# the bridge's behaviour: docs/bridge-protocol.md, "States", "One cycle" and "Bridge obligations"
from .bridge import Bridge, BridgeConfig, RxFrame

# the arm behind it: counts as docs/bridge-protocol.md, "Frames" carries them (int24 per joint)
from .plant import Plant

__all__ = ["Bridge", "BridgeConfig", "Plant", "RxFrame"]
