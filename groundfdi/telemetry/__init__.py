"""MAVLink at the edges: decoding to SI signals, tlog reading and writing, encoding."""
