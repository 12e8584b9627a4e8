"""The live monitor (``groundfdi monitor``) and the demo (``groundfdi demo``).

``daemon`` runs links, aircraft workers and alarm fan-out on asyncio;
``links`` reads and writes MAVLink; ``statustext_out`` is our own MAVLink
identity; ``board`` the operator's alarm list; ``dashboard`` the rich view;
``demo`` the simulated aircraft streaming over loopback UDP.
"""
