"""What several test modules share: board byte streams, recording helpers, the CLI as a
process, and the real clients (Node.js readers, MicroPython, R). Tests import from here,
never from each other."""
