"""The paper's own rig: the A465's motor encoders and amplifiers on a Quanser Q8-series HIL board,
driven through Quanser's Python HIL API (quanser.hardware), imported lazily (see sdk.py)."""
