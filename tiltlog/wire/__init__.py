"""The wire: the board's bytes into frames and columns.

`firmware/binary_protocol.py` is the one definition of the frame format; this package holds the
host side of it: the incremental decoder and its records, SAMPLE and TRUTH frames as numpy
columns, the unwrapped device clock, the command frames the host sends, the board's HELLO as a
typed record, and raw counts turned into physical units and the study's two raw angles.
"""
