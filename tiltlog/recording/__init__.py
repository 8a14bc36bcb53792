"""Recordings: the MCAP layout (one module), the writer, the reader and the recording model,
session metadata, JSON message bodies, and the recorder's port and terminal panel."""
