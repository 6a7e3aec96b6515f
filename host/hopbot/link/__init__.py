"""The serial link to the board (protocol.py: numbers and reply layouts, generated
by protogen.py from shared/link_protocol/protocol.toml; client.py: framing,
client, transport).

The names of both are re-exported so ``from hopbot import link`` reads as
the protocol: ``link.Client``, ``link.CMD_STATUS``, ``link.LinkError``.
"""

from hopbot.link.client import *  # noqa: F401,F403
from hopbot.link.protocol import *  # noqa: F401,F403
